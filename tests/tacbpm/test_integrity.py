"""One writer per run and no checkpoint loaded unchecked: bit rot, divergence, older checkpoints, changed inputs.

Each test is a probe that failed before (a flipped byte evaluated as a 0 % row, two resumes overwriting each
other, ``--resume model_1.pt`` replacing ``model_2.pt``, a resume at its budget adding empty segments, a
sphere teacher moved to another object by an ``--env`` flag, a relative ``--prior`` unusable from another
folder) and the behaviour that holds now.
"""

import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile

import pytest
import torch
from test_failures import one_line_error, snapshot  # beside this file

from tacbpm.checkpoints import read_checkpoint
from tacbpm.cli import eval as eval_cli
from tacbpm.cli import train as train_cli
from tacbpm.files import LOCK_INFO, RunBusyError, RunLock, atomic_save

TINY = ["--task", "InHandAnyPose", "--object", "sphere_0.5", "--device", "cpu", "--no-progress", "--num-envs", "4"]
TINY += ["--agent.num-steps-per-env", "4", "--agent.save-interval", "1"]


def train(*argv):
    return train_cli.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def run_dir(tiny_run):
    return tiny_run  # tests/conftest.py: trained once per session


@pytest.fixture
def run(run_dir, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    return copy


def flip_a_weight_byte(path):
    """Flip one byte inside the largest tensor of a ``torch.save`` archive (its CRC no longer matches)."""
    with zipfile.ZipFile(path) as archive:
        info = max(archive.infolist(), key=lambda i: i.file_size)
    data = bytearray(path.read_bytes())
    name_len, extra_len = (int.from_bytes(data[info.header_offset + k : info.header_offset + k + 2], "little")
                           for k in (26, 28))  # fmt: skip
    start = info.header_offset + 30 + name_len + extra_len
    data[start + info.file_size // 2] ^= 0x40
    path.write_bytes(bytes(data))


def test_a_flipped_byte_is_refused_by_eval_and_resume_falls_back(run, tmp_path, capsys):
    newest = run / "model_1.pt"
    flip_a_weight_byte(newest)
    assert torch.load(newest, weights_only=False)["iter"] == 1  # torch itself reads it as a different policy
    with pytest.raises(ValueError, match="CRC"):
        read_checkpoint(newest)
    capsys.readouterr()
    argv = ["--checkpoint", str(newest), "--objects", "sphere_0.5", "--episodes", "2", "--num-envs", "2"]
    assert eval_cli.main([*argv, "--out", str(tmp_path / "eval")]) == 2  # was: a 0 % row, exit 0
    one_line_error(capsys, "model_1.pt", "CRC")
    assert train("--resume", run, "--max-iterations", "2") == 0  # was: a crash
    out = capsys.readouterr()
    assert "skipping" in out.err and "CRC" in out.err and "from model_0.pt" in out.out
    assert read_checkpoint(newest)["iter"] == 1  # iteration 1 ran again from model_0 and was saved whole


def test_a_checkpoint_with_non_finite_weights_does_not_load(run):
    payload = read_checkpoint(run / "model_1.pt")
    state = payload["actor_state_dict"] if "actor_state_dict" in payload else payload["model_state_dict"]
    key = next(k for k, v in state.items() if v.is_floating_point())
    state[key][0] = float("nan")
    atomic_save(payload, run / "model_1.pt")
    with pytest.raises(ValueError, match=f"non-finite values in .*{key}"):
        read_checkpoint(run / "model_1.pt")


def test_a_locked_run_refuses_a_second_writer_and_names_the_holder(run, capsys):
    before = snapshot(run)
    lock = RunLock(run)
    try:
        with pytest.raises(RunBusyError, match="in use by another run"):
            RunLock(run)
        capsys.readouterr()
        assert train("--resume", run, "--max-iterations", "3") == 2
        one_line_error(capsys, str(run), f"pid {os.getpid()}")
    finally:
        lock.release()
    assert snapshot(run) == before
    assert not (run / LOCK_INFO).exists()


def test_two_concurrent_resumes_one_trains_the_other_is_refused(run, capsys):
    first = subprocess.Popen(
        [sys.executable, "-m", "tacbpm.cli.train", "--resume", str(run), "--max-iterations", "400"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        deadline = time.time() + 240
        while not (run / "model_2.pt").exists():  # the first one holds the folder and trains
            assert first.poll() is None and time.time() < deadline, first.stdout.read() if first.poll() else "slow"
            time.sleep(0.2)
        capsys.readouterr()
        assert train("--resume", run, "--max-iterations", "3") == 2  # was: both trained, overwriting each other
        one_line_error(capsys, "in use by another run", f"pid {first.pid}")
    finally:
        first.send_signal(signal.SIGTERM)
        out, _ = first.communicate(timeout=120)
    assert first.returncode == 128 + signal.SIGTERM, out
    assert not (run / LOCK_INFO).exists()
    assert train("--resume", run, "--max-iterations", "1") == 0  # free again once the first has ended


def test_resume_from_an_older_checkpoint_is_refused_while_a_newer_one_exists(run, capsys):
    before = snapshot(run)
    assert train("--resume", run / "model_0.pt", "--max-iterations", "3") == 2  # was: model_1.pt overwritten
    one_line_error(capsys, "model_0.pt", "newer checkpoints (model_1.pt)")
    assert snapshot(run) == before


def test_a_run_at_its_budget_says_so_and_writes_nothing(run, capsys):
    before = snapshot(run)
    for _ in range(2):
        assert train("--resume", run, "--max-iterations", "2") == 0  # was: an empty config and log segment each
        assert "already reached its budget (2 of 2 iterations)" in capsys.readouterr().out
    assert snapshot(run) == before


def test_an_env_flag_cannot_move_a_resumed_run_to_another_object(run, capsys):
    before = snapshot(run)
    assert train("--resume", run, "--max-iterations", "3", "--env.scene.objects", "block_03") == 2
    one_line_error(capsys, "env.scene.objects", "block_03", "sphere_0.5")
    assert snapshot(run) == before


def test_a_moved_prior_is_found_by_content_and_another_is_refused(tmp_path, capsys, monkeypatch):
    import tacbpm_tasks
    from tests.tacbpm.test_residual_latent import make_bundle

    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=4, seed=2)
    (tmp_path / "a").mkdir()
    make_bundle(env, tmp_path / "a" / "prior.pt")
    other = make_bundle(env, tmp_path / "other.pt", teachers=("sphere_0.7",))
    monkeypatch.chdir(tmp_path / "a")
    down = [*TINY[:3], "block_03", *TINY[4:], "--log-root", tmp_path / "runs"]
    assert train(*down, "--prior", "prior.pt", "--max-iterations", "1") == 0  # relative, as users type it
    (run,) = (tmp_path / "runs" / "InHandAnyPose").iterdir()
    config = (run / "config.yaml").read_text()
    assert f"prior: {tmp_path / 'a' / 'prior.pt'}" in config and "prior_sha256: " in config
    monkeypatch.chdir(tmp_path)
    shutil.move(tmp_path / "a" / "prior.pt", tmp_path / "moved.pt")
    assert train("--resume", run, "--max-iterations", "2") == 2  # the recorded file is gone: say so, name the flag
    one_line_error(capsys, "is not there", "--prior")
    assert train("--resume", run, "--max-iterations", "2", "--prior", other) == 2  # another file: refused
    one_line_error(capsys, "not the file the run was started with")
    assert train("--resume", run, "--max-iterations", "2", "--prior", "moved.pt") == 0  # the same content: accepted
    assert f"prior: {tmp_path / 'moved.pt'}" in (run / "config.1.yaml").read_text()


@pytest.mark.parametrize("payload", [{"a": torch.zeros(2)}, {"kind": "ppo", "iter": 0}], ids=["foreign", "partial"])
@pytest.mark.parametrize("command", ["export", "play", "distill", "eval"])
def test_a_file_that_is_no_tacbpm_checkpoint_is_one_line(tmp_path, capsys, command, payload):
    import importlib

    path = tmp_path / "other.pt"
    torch.save(payload, path)
    argv = {
        "export": ["--checkpoint", path, "--out", tmp_path / "p.onnx"],
        "play": ["--checkpoint", path, "--num-envs", "2", "--steps", "2"],
        "distill": ["--teachers", path, "--num-envs", "2", "--max-iterations", "1"],
        "eval": ["--checkpoint", path, "--objects", "sphere_0.5", "--episodes", "2", "--num-envs", "2"],
    }[command]
    main = importlib.import_module(f"tacbpm.cli.{command}").main
    assert main([str(a) for a in argv]) == 2  # was: "'env'", "missing key 'config'"
    line = one_line_error(capsys, str(path))
    assert ("not a tacbpm checkpoint" if "a" in payload else "incomplete tacbpm ppo checkpoint") in line


def test_a_full_disk_names_the_checkpoint_even_when_closing_the_log_fails_too(tmp_path, capsys, monkeypatch):
    import errno

    from tacbpm.logging.mcap_log import McapLogWriter

    real_save, real_stop = torch.save, McapLogWriter.stop

    def full_disk(obj, f, *a, **k):
        real_save(obj, f, *a, **k)
        raise OSError(errno.ENOSPC, "No space left on device")

    def close_fails(self):
        real_stop(self)
        raise OSError(errno.ENOSPC, "No space left on device")  # as a buffered close reports it: no file name

    monkeypatch.setattr(torch, "save", full_disk)
    monkeypatch.setattr(McapLogWriter, "stop", close_fails)
    assert train(*TINY, "--max-iterations", "1", "--log-root", tmp_path / "runs") == 2
    last = capsys.readouterr().err.splitlines()[-1]
    assert "model_0.pt" in last and "disk full at" in last, last  # was: "disk full; free space"


def test_a_run_name_with_a_slash_is_refused_before_any_folder(tmp_path, capsys):
    assert train(*TINY, "--max-iterations", "1", "--log-root", tmp_path / "runs", "--name", "a/b") == 2
    one_line_error(capsys, "--name 'a/b'")
    assert not (tmp_path / "runs").exists()  # was: empty folders runs/InHandAnyPose/<stamp>_a/


def test_a_run_dir_given_is_the_run_folder_and_one_with_checkpoints_is_refused(tmp_path, capsys):
    run = tmp_path / "planned" / "teachers"
    assert train(*TINY, "--max-iterations", "1", "--run-dir", run) == 0  # where a pipeline recorded it would go
    assert (run / "model_0.pt").is_file() and (run / "config.yaml").is_file()
    capsys.readouterr()
    assert train(*TINY, "--max-iterations", "1", "--run-dir", run) == 2
    one_line_error(capsys, "holds a run's checkpoints: --resume it")
    assert train("--resume", run, "--run-dir", tmp_path / "x", "--max-iterations", "2") == 2
    one_line_error(capsys, "--run-dir names a new run's folder")
