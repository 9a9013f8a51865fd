"""How runs travel: tacbpm.runs.pack and unpack, the one tar pair the tools use."""

import io
import tarfile

import pytest

from tacbpm.runs import pack, unpack


def test_pack_and_unpack_carry_files_and_bytes_and_keep_what_is_there(tmp_path):
    (tmp_path / "config.yaml").write_text("seed: 1\n")
    tar = pack(tmp_path / "out" / "run.tar", [("r/config.yaml", tmp_path / "config.yaml"), ("r/model_0.pt", b"\x00ck")])
    assert not list((tmp_path / "out").glob("*.tmp"))  # written beside, then renamed
    assert unpack(tar) == {"r/config.yaml": b"seed: 1\n", "r/model_0.pt": b"\x00ck"}
    dest = tmp_path / "dest"
    (dest / "r").mkdir(parents=True)
    (dest / "r" / "config.yaml").write_text("seed: 2\n")  # already there: kept
    assert list(unpack(tar.read_bytes(), dest, keep_existing=True)) == ["r/model_0.pt"]
    assert (dest / "r" / "config.yaml").read_text() == "seed: 2\n" and (dest / "r" / "model_0.pt").is_file()


def test_unpack_refuses_names_outside_its_folder_links_and_a_broken_tar(tmp_path):
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        info = tarfile.TarInfo("../escape.txt")
        info.size = 1
        tar.addfile(info, io.BytesIO(b"x"))
    with pytest.raises(ValueError, match="not a readable tar"):
        unpack(buf.getvalue(), tmp_path)
    assert not (tmp_path.parent / "escape.txt").exists()
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        link = tarfile.TarInfo("link")
        link.type, link.linkname = tarfile.SYMTYPE, "config.yaml"
        tar.addfile(link)
    with pytest.raises(ValueError, match="link is not a plain file"):
        unpack(buf.getvalue())
    (tmp_path / "cut.tar").write_bytes(b"not a tar at all" * 40)
    with pytest.raises(ValueError, match="cut.tar: not a readable tar"):
        unpack(tmp_path / "cut.tar")
