"""Runs that survive bad input and failures: each test is a command that broke a run before, and what holds now.

A failed resume leaves the run untouched; errors after parsing are one line with exit 2 and no folder;
a corrupt newest checkpoint falls back to the previous one; a wrong-task checkpoint is refused before any
episode; a full disk is named and leaves no temporary file.
"""

import errno
import os
import shutil

import pytest
import torch

from tacbpm.checkpoints import latest_checkpoint, read_checkpoint
from tacbpm.cli import eval as eval_cli
from tacbpm.cli import train as train_cli
from tacbpm.files import CheckpointWriteError, atomic_save, remove_stale_tmp

TINY = ["--task", "InHandAnyPose", "--object", "sphere_0.5", "--device", "cpu", "--no-progress", "--num-envs", "4"]
TINY += ["--agent.num-steps-per-env", "4", "--agent.save-interval", "1"]


def train(*argv):
    return train_cli.main(list(argv))


@pytest.fixture(scope="module")
def run_dir(tiny_run):
    return tiny_run  # tests/conftest.py: trained once per session


def snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for needle in needles:
        assert needle in err[0], err[0]
    return err[0]


def test_a_failed_resume_leaves_the_run_untouched(run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    before = snapshot(run)
    capsys.readouterr()
    assert train("--resume", str(run), "--task", "AxisRotation") == 2  # was: a traceback and a rewritten config
    one_line_error(capsys, "AxisRotation")
    assert snapshot(run) == before
    loose = tmp_path / "dict.pt"
    shutil.copy(run / "model_1.pt", loose)  # a checkpoint outside its run (was: "config file not found")
    assert train("--resume", str(loose)) == 2
    one_line_error(capsys, f"--resume {loose}: not a run folder or a run's checkpoint (no config.yaml beside it")


def test_a_good_resume_adds_its_own_config_and_keeps_the_original(run_dir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    original = (run / "config.yaml").read_bytes()
    assert train("--resume", str(run), "--max-iterations", "3") == 0
    assert (run / "config.yaml").read_bytes() == original
    assert "--max-iterations 3" in (run / "config.1.yaml").read_text()
    assert latest_checkpoint(run).name == "model_2.pt"


def test_a_corrupt_newest_checkpoint_falls_back_to_the_previous(run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    newest = run / "model_1.pt"
    newest.write_bytes(newest.read_bytes()[:1000])  # a save cut short
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        read_checkpoint(newest)
    capsys.readouterr()
    assert train("--resume", str(run), "--max-iterations", "2") == 0  # was: a zip-archive traceback
    out = capsys.readouterr()
    assert "skipping" in out.err and "model_1.pt" in out.err and "from model_0.pt" in out.out
    assert read_checkpoint(run / "model_1.pt")["iter"] == 1  # iteration 1 ran again from model_0


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--device", "cuda:7"], "cuda:7"),
        (["--device", "banana"], "banana"),
    ],
)
def test_bad_device_is_one_line_and_no_folder(tmp_path, capsys, flags, needle):
    root = tmp_path / "runs"
    assert train(*TINY, "--max-iterations", "1", "--log-root", str(root), *flags) == 2
    one_line_error(capsys, needle)
    assert not root.exists()


def test_unwritable_log_root_is_one_line_and_no_folder(tmp_path, capsys):
    blocker = tmp_path / "file.txt"  # a log root below a file cannot be made, also by root
    blocker.write_text("x")
    assert train(*TINY, "--max-iterations", "1", "--log-root", str(blocker / "runs")) == 2
    one_line_error(capsys, "file.txt", "not a folder")
    if os.geteuid() != 0:  # root writes read-only folders
        root = tmp_path / "ro"
        root.mkdir()
        root.chmod(0o500)
        try:
            assert train(*TINY, "--max-iterations", "1", "--log-root", str(root)) == 2
            one_line_error(capsys, "not writable", str(root))
            assert list(root.iterdir()) == []
        finally:
            root.chmod(0o700)


def test_truncated_checkpoint_to_eval_and_pretrained_is_one_line(run_dir, tmp_path, capsys):
    bad = tmp_path / "model_9.pt"
    bad.write_bytes((run_dir / "model_1.pt").read_bytes()[:2000])
    argv = ["--checkpoint", str(bad), "--objects", "sphere_0.5", "--episodes", "2", "--num-envs", "2"]
    assert eval_cli.main([*argv, "--out", str(tmp_path)]) == 2
    one_line_error(capsys, "model_9.pt", "not a readable checkpoint")
    root = tmp_path / "runs"
    flags = ["--variant", "pretrained-actor", "--pretrained", str(bad), "--log-root", str(root)]
    assert train(*TINY, "--max-iterations", "1", *flags) == 2
    one_line_error(capsys, "not a readable checkpoint")
    assert not root.exists()


def test_a_wrong_task_checkpoint_is_refused_before_any_episode(run_dir, tmp_path, capsys, monkeypatch):
    episodes = []
    monkeypatch.setattr("tacbpm.eval.protocol.collect_episodes", lambda *a, **k: episodes.append(a))
    ckpt = str(run_dir / "model_1.pt")
    assert eval_cli.main(["--table", "grasp", "--runs", f"ours={ckpt}", "--out", str(tmp_path)]) == 2
    one_line_error(capsys, "GraspAnyPose", "InHandAnyPose")
    argv = ["--checkpoint", ckpt, "--task", "AxisRotation", "--objects", "sphere_0.5", "--out", str(tmp_path)]
    assert eval_cli.main(argv) == 2
    one_line_error(capsys, "AxisRotation")
    assert episodes == []


def test_a_full_disk_is_named_and_leaves_no_tmp(tmp_path, monkeypatch):
    real_save = torch.save

    def full_disk(obj, f, *a, **k):
        real_save(obj, f, *a, **k)  # part of it reached the disk
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    target = tmp_path / "model_1.pt"
    with pytest.raises(CheckpointWriteError, match=f"disk full at {tmp_path}"):
        atomic_save({"iter": 1}, target)
    assert list(tmp_path.iterdir()) == []  # neither the checkpoint nor its .tmp


def test_a_tmp_left_by_a_killed_save_is_removed_at_the_next_start(run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    (run / "model_5.pt.tmp").write_bytes(b"half")
    assert remove_stale_tmp(run) == [run / "model_5.pt.tmp"] and not (run / "model_5.pt.tmp").exists()
    (run / "model_5.pt.tmp").write_bytes(b"half")
    assert train("--resume", str(run), "--max-iterations", "3") == 0  # a resume that trains (at its budget: no write)
    assert not (run / "model_5.pt.tmp").exists() and "model_5.pt.tmp" in capsys.readouterr().err
