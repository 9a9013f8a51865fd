"""Zoo entries by name (``zoo:<name>``): resolved to their file with its SHA-256 checked, or a clear error."""

import pytest
import yaml

from tacbpm import zoo


@pytest.fixture
def tiny_zoo(tmp_path, monkeypatch):
    from tacbpm.files import file_sha256

    (tmp_path / "teachers_spheres").mkdir()
    for rel in ("a.pt", "teachers_spheres/teacher_sphere_0.3.pt"):
        (tmp_path / rel).write_bytes(rel.encode())
    manifest = {
        "a": {"file": "a.pt", "sha256": file_sha256(tmp_path / "a.pt")},
        "teachers_spheres/teacher_sphere_0.3": {"file": "teachers_spheres/teacher_sphere_0.3.pt"},
    }
    (tmp_path / "manifest.yaml").write_text(yaml.safe_dump(manifest))
    monkeypatch.setenv("TACBPM_ZOO", str(tmp_path))
    return tmp_path


def test_names_entries_and_folders_resolve(tiny_zoo):
    assert zoo.resolve("some/path.pt") == "some/path.pt"  # not a zoo name: as given
    assert zoo.resolve("zoo:a") == str(tiny_zoo / "a.pt")
    assert zoo.resolve("zoo:teacher_sphere_0.3") == str(tiny_zoo / "teachers_spheres" / "teacher_sphere_0.3.pt")
    assert zoo.resolve("zoo:teachers_spheres") == str(tiny_zoo / "teachers_spheres")  # a folder (--teachers)
    assert zoo.resolve_list("x.pt, zoo:a") == f"x.pt,{tiny_zoo / 'a.pt'}"


def test_an_unknown_name_lists_the_zoo_and_a_changed_file_is_refused(tiny_zoo):
    with pytest.raises(zoo.ZooError, match=r"'nope' is not in the zoo .*: a, teachers_spheres/teacher_sphere_0.3"):
        zoo.resolve("zoo:nope")
    (tiny_zoo / "a.pt").write_bytes(b"changed")
    with pytest.raises(zoo.ZooError, match="a.pt: its SHA-256 is not the one manifest entry 'a' records"):
        zoo.resolve("zoo:a")


def test_the_checkout_zoo_is_found_and_its_teacher_resolves(monkeypatch, repo_root):
    monkeypatch.delenv("TACBPM_ZOO", raising=False)
    assert zoo.zoo_root() == repo_root / "zoo"
    assert zoo.resolve("zoo:teacher_sphere_0.5") == str(repo_root / "zoo" / "teacher_sphere_0.5.pt")
