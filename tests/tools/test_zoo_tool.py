"""``tools/zoo.py``: what it adds is checked (object, commit, card, the file), its manifest records each file's
SHA-256, and a broken manifest, file or entry is refused in one line."""

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from tools import zoo as z

REPO = Path(__file__).resolve().parents[2]
CARD = "NVIDIA H100 80GB HBM3"


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture
def zoo_dir(tmp_path, monkeypatch):
    """An empty zoo in ``tmp_path`` (zoo.py's ZOO) and a tiny PPO checkpoint to add to it."""
    monkeypatch.setattr(z, "ZOO", tmp_path / "zoo")
    ckpt = tmp_path / "run" / "model_3.pt"
    ckpt.parent.mkdir()
    torch.save({"kind": "ppo", "iter": 3, "env_steps": 96, "config": {"task": "InHandAnyPose", "command": "train"},
                "actor_state_dict": {"mlp.0.weight": torch.ones(2, 2)}, "critic_state_dict": {}, "card": CARD},
               ckpt)  # fmt: skip
    return tmp_path / "zoo", ckpt


@pytest.fixture(scope="module")
def commit():
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                          check=True).stdout.strip()  # fmt: skip


def zoo_main(capsys, *argv):
    """``zoo.py argv``: (exit code, stderr)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["zoo.py", *argv])
        code = z.main()
    return code, capsys.readouterr().err


def refused(capsys, *argv):
    code, err = zoo_main(capsys, *argv)
    assert code == 2 and err.startswith("zoo.py: error: ") and err.count("\n") == 1, (code, err)
    return err


def add_args(ckpt, *, commit, obj="sphere_0.5", card=CARD, name="teacher_sphere_0.5"):
    return ["add", name, str(ckpt), "--object", obj, "--commit", commit, "--card", card]


def test_add_writes_the_slim_file_and_its_sha256(zoo_dir, commit, capsys):
    zoo, ckpt = zoo_dir
    code, err = zoo_main(capsys, *add_args(ckpt, commit=commit))
    assert code == 0, err
    entry = yaml.safe_load((zoo / "manifest.yaml").read_text())["teacher_sphere_0.5"]
    assert entry["sha256"] == sha256(zoo / "teacher_sphere_0.5.pt") and entry["commit"] == commit


@pytest.mark.parametrize(
    ("bad", "named"),
    [({"obj": "banana"}, "'banana'"), ({"commit": "HEAD"}, "'HEAD'"), ({"commit": "0123456"}, "'0123456'"),
     ({"commit": "main"}, "'main'"), ({"card": "CPU"}, "'CPU'")],
)  # fmt: skip
def test_add_refuses_what_is_not_an_object_commit_or_card(zoo_dir, commit, capsys, bad, named):
    zoo, ckpt = zoo_dir
    assert named in refused(capsys, *add_args(ckpt, **({"commit": commit} | bad)))
    assert not zoo.exists()


def test_add_keeps_an_entry_of_the_same_name_and_records_the_card_the_run_trained_on(zoo_dir, commit, capsys):
    """Was: the GPU-trained teacher and its evaluation replaced by a 3-iteration CPU run labelled with an H100."""
    zoo, ckpt = zoo_dir
    assert zoo_main(capsys, *add_args(ckpt, commit=commit))[0] == 0
    manifest = (zoo / "manifest.yaml").read_text()
    cpu_run = ckpt.with_name("model_4.pt")
    torch.save({**torch.load(ckpt, weights_only=False), "card": "CPU", "iter": 4}, cpu_run)
    assert "'teacher_sphere_0.5' exists (NVIDIA H100 80GB HBM3" in refused(capsys, *add_args(cpu_run, commit=commit))
    assert (zoo / "manifest.yaml").read_text() == manifest
    said = refused(capsys, *add_args(cpu_run, commit=commit), "--replace")
    assert f"--card 'NVIDIA H100 80GB HBM3': {cpu_run} was trained on 'CPU'" in said  # the flag alone is not enough
    older = ckpt.with_name("model_5.pt")
    torch.save({k: v for k, v in torch.load(ckpt, weights_only=False).items() if k != "card"}, older)
    assert "does not record the card it trained on" in refused(capsys, *add_args(older, commit=commit, name="x"))
    assert zoo_main(capsys, *add_args(ckpt, commit=commit), "--replace")[0] == 0


def test_add_refuses_a_commit_that_is_a_tree(zoo_dir, commit, capsys):
    zoo, ckpt = zoo_dir
    tree = subprocess.run(["git", "rev-parse", "HEAD^{tree}"], cwd=REPO, capture_output=True, text=True).stdout
    assert "not a commit in this repository" in refused(capsys, *add_args(ckpt, commit=tree.strip()))
    assert not zoo.exists()


@pytest.mark.parametrize("cmd", ["add", "slim"])
def test_add_and_slim_refuse_a_truncated_checkpoint(zoo_dir, commit, capsys, tmp_path, cmd):
    zoo, ckpt = zoo_dir
    ckpt.write_bytes(ckpt.read_bytes()[:300])
    argv = add_args(ckpt, commit=commit) if cmd == "add" else ["slim", str(ckpt), str(tmp_path / "slim.pt")]
    assert "model_3.pt" in refused(capsys, *argv)
    assert not zoo.exists() and not (tmp_path / "slim.pt").exists()


@pytest.mark.parametrize("text", ["a: [\n", "- a list\n", "x: 3\n", "x: {task: InHandAnyPose}\n"])
@pytest.mark.parametrize("cmd", ["add", "eval"])
def test_a_malformed_manifest_is_refused_in_one_line(zoo_dir, commit, capsys, text, cmd):
    zoo, ckpt = zoo_dir
    zoo.mkdir()
    (zoo / "manifest.yaml").write_text(text)
    argv = add_args(ckpt, commit=commit) if cmd == "add" else ["eval"]
    assert "manifest.yaml" in refused(capsys, *argv)
    assert sorted(p.name for p in zoo.iterdir()) == ["manifest.yaml"]
    assert (zoo / "manifest.yaml").read_text() == text


def test_eval_and_add_refuse_a_file_that_does_not_match_its_sha256(zoo_dir, commit, capsys, monkeypatch):
    zoo, ckpt = zoo_dir
    assert zoo_main(capsys, *add_args(ckpt, commit=commit))[0] == 0
    ran = []
    monkeypatch.setattr("tacbpm.cli.eval.main", lambda argv: ran.append(argv) or 0)
    (zoo / "teacher_sphere_0.5.pt").write_bytes(b"not the file that was added")
    before = (zoo / "manifest.yaml").read_text()
    assert "teacher_sphere_0.5.pt" in refused(capsys, "eval")
    assert "teacher_sphere_0.5.pt" in refused(
        capsys, *add_args(ckpt, commit=commit, name="teacher_b", obj="sphere_0.7")
    )
    assert not ran and (zoo / "manifest.yaml").read_text() == before and not (zoo / "teacher_b.pt").exists()


def test_eval_takes_an_entry_without_sha256(zoo_dir, commit, capsys, monkeypatch):
    """The entries added before the manifest held hashes still evaluate."""
    zoo, ckpt = zoo_dir
    assert zoo_main(capsys, *add_args(ckpt, commit=commit))[0] == 0
    manifest = yaml.safe_load((zoo / "manifest.yaml").read_text())
    del manifest["teacher_sphere_0.5"]["sha256"]
    (zoo / "manifest.yaml").write_text(yaml.safe_dump(manifest))
    ran = []
    monkeypatch.setattr("tacbpm.cli.eval.main", lambda argv: ran.append(argv) or 0)
    assert zoo_main(capsys, "eval")[0] == 0
    (argv,) = ran
    assert argv[argv.index("--objects") + 1] == "sphere_0.5"


def test_the_committed_manifest_records_each_file_sha256():
    manifest = yaml.safe_load((REPO / "zoo" / "manifest.yaml").read_text())
    for name, entry in manifest.items():
        assert entry.get("sha256") == sha256(REPO / "zoo" / entry["file"]), name
