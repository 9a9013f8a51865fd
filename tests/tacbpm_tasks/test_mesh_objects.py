"""Your own object: a mesh file builds, steps, trains and evaluates; bad meshes are clear errors."""

import json
import subprocess
import sys
import warnings

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.assets.mesh_objects import mesh_object
from tacbpm_tasks.assets.objects import load_mesh_object


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    import trimesh

    root = tmp_path_factory.mktemp("meshes")
    trimesh.creation.box((0.04, 0.05, 0.06)).export(root / "block.obj")
    trimesh.creation.annulus(r_min=0.012, r_max=0.03, height=0.03).export(root / "ring.stl")  # not convex
    return root


def test_a_mesh_file_is_an_object_with_its_properties(meshes):
    block = tacbpm_tasks.get_object(str(meshes / "block.obj"))
    assert block.family == "mesh" and block.longest_side == pytest.approx(0.06)
    assert block.mass == pytest.approx(500.0 * 0.04 * 0.05 * 0.06)  # the default density
    name = mesh_object(meshes / "block.obj", scale=0.5, mass=0.05, friction=1.1)
    assert name.endswith("block.obj?scale=0.5&mass=0.05&friction=1.1")
    small = tacbpm_tasks.get_object(name)
    assert small.longest_side == pytest.approx(0.03) and small.mass == 0.05 and small.friction == 1.1
    assert len(small.parts) == 1  # convex: one part
    spec = tacbpm_tasks.ObjectSpec.from_mesh(str(meshes / "block.obj"), scale=0.5, mass=0.05, friction=1.1)
    assert spec == small  # the same object, by spec or by name
    env = tacbpm_tasks.make("InHandAnyPose", object=spec, num_envs=2)
    assert env.object_specs[0].mass == 0.05


def test_a_non_convex_mesh_is_decomposed_once_and_cached(meshes, monkeypatch):
    ring = load_mesh_object(str(meshes / "ring.stl"))
    assert len(ring.parts) >= 3  # a ring is several convex pieces
    meta = json.loads((meshes / "ring.parts" / "parts.json").read_text())
    assert len(meta["files"]) == len(ring.parts)
    import coacd

    def no_second_run(*a, **k):
        raise AssertionError("the decomposition ran again")

    monkeypatch.setattr(coacd, "run_coacd", no_second_run)
    load_mesh_object.cache_clear()
    assert len(load_mesh_object(str(meshes / "ring.stl")).parts) == len(ring.parts)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "holds no triangles"),
        ("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n", "zero extent"),
        ("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\n", "not watertight"),  # no lid
        ("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n", "0 mm thick along its thinnest axis"),  # a sheet
    ],
)
def test_bad_meshes_are_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.obj"
    path.write_text(content)
    with pytest.raises(ValueError, match=message):
        tacbpm_tasks.get_object(str(path))
    with pytest.raises(FileNotFoundError, match="not found"):
        tacbpm_tasks.get_object(str(tmp_path / "missing.obj"))
    with pytest.raises(ValueError, match="unknown property 'colour'"):
        tacbpm_tasks.get_object(f"{path}?colour=red")


def test_meshes_no_hand_can_hold_are_refused_with_the_numbers(tmp_path, monkeypatch, capsys):
    """Was: a box written in millimetres trained as a 100 m, 500,000 t object; a sheet, inverted faces and a
    1.3 M-face scan went through without a word."""
    import trimesh

    from tacbpm.cli import train as train_cli
    from tacbpm_tasks.assets import mesh_objects

    trimesh.creation.box((100.0, 100.0, 100.0)).export(tmp_path / "box_mm.stl")  # 100 mm, written in millimetres
    with pytest.raises(ValueError, match=r"is 100 m across at scale 1.*in millimetres, give box_mm.stl\?scale=0.001"):
        tacbpm_tasks.get_object(str(tmp_path / "box_mm.stl"))
    assert tacbpm_tasks.get_object(f"{tmp_path / 'box_mm.stl'}?scale=0.001").longest_side == pytest.approx(0.1)
    code = train_cli.main(["--object", f"{tmp_path / 'box_mm.stl'}?mass=0.05", "--num-envs", "2",
                           "--log-root", str(tmp_path / "runs")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "100 m across" in err and "scale=0.001" in err and err.count("\n") == 1
    assert not (tmp_path / "runs").exists()  # refused before any scene was built
    inverted = trimesh.creation.box((0.05, 0.05, 0.05))
    inverted.invert()
    inverted.export(tmp_path / "inverted.obj")
    with pytest.raises(ValueError, match="encloses a volume of -0.000125 m³: its faces point inwards"):
        tacbpm_tasks.get_object(str(tmp_path / "inverted.obj"))
    monkeypatch.setattr(mesh_objects, "MAX_FACES", 10)
    trimesh.creation.icosphere(subdivisions=1, radius=0.03).export(tmp_path / "scan.obj")
    with pytest.raises(ValueError, match="has 80 faces, past the 10"):
        tacbpm_tasks.get_object(str(tmp_path / "scan.obj"))


def test_a_missing_grasp_cache_names_the_command(meshes):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = tacbpm_tasks.make("InHandAnyPose", object=str(meshes / "block.obj"), num_envs=2)
    assert any("tacbpm-grasps --objects" in str(w.message) for w in caught)
    for _ in range(5):
        obs, rew, *_ = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(rew).all() and obs["object_cue"][0, 0] == pytest.approx(0.06)


# ~56 s on 2 cores: grasp search, a teacher and its evaluation on a mesh (its env and errors stay in the default suite)
@pytest.mark.slow
def test_grasps_train_and_eval_with_a_mesh_object(meshes, tmp_path):
    name = mesh_object(meshes / "block.obj", scale=0.8)
    grasps = [sys.executable, "-m", "tacbpm_tasks.grasp_search", "--objects", name, "--grasps", "2"]
    grasps += ["--batch", "8", "--max-batches", "2"]
    run = subprocess.run(grasps, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert list((meshes / "block.grasps").glob("block-*.npz"))  # beside the mesh
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the cache is found now: no warning
        env = tacbpm_tasks.make("InHandAnyPose", object=name, num_envs=2)
    assert env.grasp_table.count.tolist() == [2]
    root = tmp_path / "runs"
    train = [sys.executable, "-m", "tacbpm.cli.train", "--object", name, "--num-envs", "4", "--max-iterations", "1"]
    train += ["--agent.num-steps-per-env", "4", "--device", "cpu", "--no-progress", "--log-root", str(root)]
    run = subprocess.run(train, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    (ckpt,) = root.glob("InHandAnyPose/*/model_0.pt")
    evaluate = [sys.executable, "-m", "tacbpm.cli.eval", "--checkpoint", str(ckpt), "--objects", name]
    evaluate += ["--episodes", "4", "--num-envs", "4", "--out", str(tmp_path / "results")]
    run = subprocess.run(evaluate, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "block.obj" in run.stdout and "over 4 attempts" in run.stdout


def test_a_non_convex_mesh_on_a_read_only_share_puts_its_parts_in_the_user_cache(tmp_path, monkeypatch):
    import errno
    from pathlib import Path

    import trimesh

    share = tmp_path / "share"
    share.mkdir()
    trimesh.creation.annulus(r_min=0.01, r_max=0.028, height=0.02).export(share / "washer.stl")
    real_mkdir = Path.mkdir

    def read_only(self, *a, **k):  # as a read-only mount answers (root ignores chmod)
        if share in self.parents or self == share:
            raise OSError(errno.EROFS, "Read-only file system", str(self))
        return real_mkdir(self, *a, **k)

    monkeypatch.setattr(Path, "mkdir", read_only)
    monkeypatch.setenv("TACBPM_CACHE", str(tmp_path / "cache"))
    load_mesh_object.cache_clear()
    washer = load_mesh_object(str(share / "washer.stl"))  # was: an OSError, the object unusable
    assert len(washer.parts) >= 3 and not (share / "washer.parts").exists()
    (cached,) = (tmp_path / "cache" / "parts").iterdir()
    assert all(Path(p["file"]).parent == cached for p in washer.parts)
    import coacd

    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: pytest.fail("the decomposition ran again"))
    load_mesh_object.cache_clear()
    assert len(load_mesh_object(str(share / "washer.stl")).parts) == len(washer.parts)  # found in the cache
