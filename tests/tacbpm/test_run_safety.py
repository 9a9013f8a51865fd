"""Runs that sweeps, schedulers and full disks cannot break: each test is the command that broke a run before.

One folder per run even when two start in the same second; a resume on a full disk leaves no empty config
segment; ``--resume`` refuses the flags it would have ignored; SIGTERM and Ctrl-C save the iteration in
flight and say where to resume, also as a pipeline stage (whose rerun continues it), and keep an evaluation's
finished rows; malformed YAML/XML and failed writes are one line; every command checks its inputs before any
work; mesh-object properties are validated by name and key.
"""

import csv
import errno
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from test_failures import one_line_error, snapshot  # beside this file

import tacbpm_tasks
from tacbpm import config_io
from tacbpm import runs as run_folders
from tacbpm.checkpoints import latest_checkpoint, read_checkpoint
from tacbpm.cli import eval as eval_cli
from tacbpm.cli import pipeline as pipeline_cli
from tacbpm.cli import train as train_cli
from tacbpm.logging.mcap_log import read_messages, read_scalars

TINY = ["--task", "InHandAnyPose", "--object", "sphere_0.5", "--device", "cpu", "--no-progress", "--num-envs", "4"]
TINY += ["--agent.num-steps-per-env", "4"]


def train(*argv):
    return train_cli.main(list(argv))


@pytest.fixture(scope="module")
def run_dir(tiny_run):
    return tiny_run  # tests/conftest.py: trained once per session


def copy_run(run_dir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    return run


# 1 ------------------------------------------------------------------------------------------------------------
class _FrozenClock:
    class datetime:  # noqa: N801 (stands in for the datetime module's class)
        @staticmethod
        def now():
            import datetime

            return datetime.datetime(2026, 1, 2, 3, 4, 5)


def test_two_runs_with_one_name_in_one_second_get_two_folders(tmp_path, monkeypatch):
    """Was: one shared folder (planned early, created late with exist_ok): config of one, checkpoints of both."""
    monkeypatch.setattr(run_folders, "datetime", _FrozenClock)
    root = tmp_path / "runs"
    argv = [*TINY, "--max-iterations", "1", "--log-root", str(root), "--name", "same"]
    real_make = tacbpm_tasks.make_from_cfg
    second = []

    def make_while_another_starts(cfg):  # the second run starts while the first builds its environment
        if not second:
            second.append(None)
            second[0] = train_cli.prepare(train_cli.parse_args([*argv, "--seed", "2"]))
        return real_make(cfg)

    monkeypatch.setattr(tacbpm_tasks, "make_from_cfg", make_while_another_starts)
    first = train_cli.prepare(train_cli.parse_args([*argv, "--seed", "1"]))
    runs = {first(), second[0]()}
    assert sorted(p.name for p in runs) == ["2026-01-02_03-04-05_same", "2026-01-02_03-04-05_same-1"]
    for run in runs:
        seed = config_io.load_yaml(run / "config.yaml")["seed"]
        assert read_checkpoint(latest_checkpoint(run))["config"]["seed"] == seed
        assert [p.name for p in run.glob("config*.yaml")] == ["config.yaml"] and (run / "log.mcap").is_file()


def test_a_run_that_fails_to_start_leaves_no_folder(tmp_path, capsys, monkeypatch):
    def broken(cfg):
        raise ValueError("no scene today")

    monkeypatch.setattr(tacbpm_tasks, "make_from_cfg", broken)
    root = tmp_path / "runs"
    assert train(*TINY, "--max-iterations", "1", "--log-root", str(root)) == 2
    one_line_error(capsys, "no scene today")
    assert not root.exists()  # claimed at plan time, removed with the folders made for it


# 2 ------------------------------------------------------------------------------------------------------------
def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), as on a full disk
    resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))


def test_a_resume_on_a_full_disk_leaves_no_empty_config_segment(run_dir, tmp_path, repo_root):
    """Was: an empty config.1.yaml, and every later --resume failed with "error: 'task'"."""
    run = copy_run(run_dir, tmp_path)
    cmd = [sys.executable, "-m", "tacbpm.cli.train", "--resume", str(run), "--max-iterations", "3"]
    full = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True, preexec_fn=_limit_file_size)
    assert full.returncode == 2, full.stderr[-2000:]
    (line,) = full.stderr.strip().splitlines()[-1:]
    assert "config.1.yaml" in line and "Traceback" not in full.stderr
    assert not (run / "config.1.yaml").exists() and not list(run.glob("*.tmp"))
    assert train("--resume", str(run), "--max-iterations", "3") == 0  # space again: the resume just works
    assert latest_checkpoint(run).name == "model_2.pt"


def test_an_empty_config_segment_of_an_earlier_version_is_passed_over(run_dir, tmp_path, capsys):
    run = copy_run(run_dir, tmp_path)
    (run / "config.1.yaml").write_text("")
    assert train("--resume", str(run), "--max-iterations", "3") == 0
    assert "config.1.yaml is empty or unreadable" in capsys.readouterr().err
    assert config_io.load_yaml(run / "config.2.yaml")["task"] == "InHandAnyPose"


# 3 ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("flags", "needles"),
    [
        (["--object", "block_03"], ["--object block_03", "sphere_0.5"]),
        (["--preset", "teacher_sphere"], ["--preset applies to new runs only"]),
        (["--preset", "no_such_preset"], ["--preset applies to new runs only"]),
        (["--variant", "scratch"], ["--variant scratch"]),
    ],
)
def test_resume_refuses_the_flags_it_would_ignore(run_dir, tmp_path, capsys, flags, needles):
    """Was: exit 0, training went on with the run's own object and preset, not a word said."""
    run = copy_run(run_dir, tmp_path)
    before = snapshot(run)
    assert train("--resume", str(run), "--max-iterations", "3", *flags) == 2
    one_line_error(capsys, *needles)
    assert snapshot(run) == before


def test_resume_takes_a_flag_that_repeats_the_run(run_dir, tmp_path):
    run = copy_run(run_dir, tmp_path)
    assert train("--resume", str(run), "--max-iterations", "3", "--object", "sphere_0.5") == 0


# 4 ------------------------------------------------------------------------------------------------------------
def _start_long_run(repo_root, root):
    cmd = [sys.executable, "-m", "tacbpm.cli.train", *TINY, "--max-iterations", "100000"]
    cmd += ["--agent.save-interval", "100000", "--log-root", str(root)]
    proc = subprocess.Popen(cmd, cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:  # until iteration 1 is in the log
        logs = list(root.glob("InHandAnyPose/*/log.mcap"))
        if logs and len(read_scalars(logs[0]).get("Perf/total_fps", {})) >= 2:
            return proc, logs[0].parent
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"the run did not reach iteration 1: {proc.communicate()[1][-2000:]}")


@pytest.mark.parametrize(
    ("sig", "code"),
    [
        (signal.SIGTERM, 143),
        pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow),
        pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow),
    ],  # one signal path: SIGHUP's is the unit test below
)
def test_a_signal_saves_the_iteration_in_flight_and_says_where_to_resume(repo_root, tmp_path, sig, code):
    """Was: SIGTERM ended the run at once without a save (rc 143); Ctrl-C an 18-line traceback and a .tmp; SIGHUP
    (a closed terminal or ssh session) killed it at once, losing up to save_interval iterations."""
    proc, run = _start_long_run(repo_root, tmp_path / "runs")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    last = err.strip().splitlines()[-1]
    logged = max(read_scalars(run / "log.mcap")["Perf/total_fps"])
    ckpt = run / f"model_{logged}.pt"
    assert f"saved {ckpt}" in last and f"--resume {run}" in last
    assert read_checkpoint(ckpt)["iter"] == logged  # the iteration in flight finished and is the checkpoint
    assert not list(run.glob("*.tmp"))
    topics = [t for t, _ in read_messages(run / "log.mcap")]
    assert topics.count("/checkpoints") == 1  # the MCAP log was closed after the save, with its event
    if sig == signal.SIGTERM:  # and the run goes on from there
        assert train("--resume", str(run), "--max-iterations", str(logged + 2)) == 0
        assert read_checkpoint(latest_checkpoint(run))["iter"] == logged + 1


@pytest.mark.slow
def test_a_second_signal_stops_at_once(repo_root, tmp_path):
    proc, run = _start_long_run(repo_root, tmp_path / "runs")
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "Traceback" not in err
    assert not list(run.glob("*.tmp"))


# 5 ------------------------------------------------------------------------------------------------------------
def test_malformed_yaml_is_one_line_naming_the_file_and_line(run_dir, tmp_path, capsys):
    """Was: a yaml.parser.ParserError traceback (exit 1) for a preset, a hand YAML and a hand-edited config."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("agent:\n  learning_rate: [1e-3\n")
    root = tmp_path / "runs"
    assert train(*TINY, "--preset", str(bad), "--log-root", str(root)) == 2
    one_line_error(capsys, "bad.yaml", "not valid YAML", "line 3")
    assert train(*TINY, "--robot", str(bad), "--log-root", str(root)) == 2
    one_line_error(capsys, "bad.yaml", "not valid YAML")
    run = copy_run(run_dir, tmp_path)
    (run / "config.yaml").write_text("task: InHandAnyPose\nenv: {scene: [\n")
    assert train("--resume", str(run), "--max-iterations", "3") == 2
    one_line_error(capsys, "config.yaml", "not valid YAML")
    assert not root.exists()


def test_a_truncated_mjcf_is_one_line(tmp_path, capsys, repo_root):
    hand = repo_root / "robots" / "tacbpm_hand" / "hand.xml"
    cut = tmp_path / "hand.xml"
    cut.write_text(hand.read_text()[:3000])
    spec = tmp_path / "hand.yaml"
    hand_spec = tacbpm_tasks.default_hand()
    fields = {"joint_names": list(hand_spec.joint_names), "fingertip_bodies": list(hand_spec.fingertip_bodies)}
    spec.write_text("path: hand.xml\n" + "".join(f"{k}: {json.dumps(v)}\n" for k, v in fields.items()))
    root = tmp_path / "runs"
    assert train(*TINY, "--robot", str(spec), "--max-iterations", "1", "--log-root", str(root)) == 2
    one_line_error(capsys, "hand.xml", "not well-formed XML", "line")
    assert not root.exists()


def test_a_full_disk_while_logging_is_one_line(tmp_path, capsys, monkeypatch):
    """Was: an OSError traceback from inside the MCAP writer (and from rsl_rl's git-diff snapshot)."""
    import mcap.writer

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(mcap.writer.Writer, "flush", full)
    root = tmp_path / "runs"
    assert train(*TINY, "--max-iterations", "1", "--log-root", str(root)) == 2
    one_line_error(capsys, "MCAP log", "log.mcap", "disk full at")
    monkeypatch.undo()

    def no_space_for_the_diff(self):  # as rsl_rl's f.write reports it: no file name (was: "disk full; free space")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("rsl_rl.utils.logger.Logger._store_code_state", no_space_for_the_diff)
    assert train(*TINY, "--max-iterations", "1", "--log-root", str(root)) == 2
    one_line_error(capsys, "code state (rsl_rl's git diff)", "/git: disk full at")


def test_a_read_only_pipeline_out_is_one_line_and_no_folder(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert pipeline_cli.main(["--preset", "tiny", "--out", str(blocker / "out")]) == 2
    one_line_error(capsys, "--out", "file.txt", "not a folder")
    assert pipeline_cli.main(["--preset", "tiny", "--device", "cuda:7", "--out", str(tmp_path / "p")]) == 2
    one_line_error(capsys, "cuda:7")  # was three lines and an empty --out
    assert not (tmp_path / "p").exists()


# 6 ------------------------------------------------------------------------------------------------------------
def test_eval_checks_every_name_checkpoint_and_out_before_any_episode(run_dir, tmp_path, capsys, monkeypatch):
    """Was: the first row evaluated in full before the typo in the second was refused; --out found unwritable
    only after every episode ran."""
    episodes = []
    monkeypatch.setattr("tacbpm.cli.eval.evaluate_row", lambda *a, **k: episodes.append(a))
    ckpt = str(run_dir / "model_1.pt")
    argv = ["--checkpoint", ckpt, "--episodes", "2", "--num-envs", "2"]
    assert eval_cli.main([*argv, "--objects", "sphere_0.5,spehre_0.7", "--out", str(tmp_path)]) == 2
    one_line_error(capsys, "spehre_0.7")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert eval_cli.main([*argv, "--objects", "sphere_0.5", "--out", str(blocker / "out")]) == 2
    one_line_error(capsys, "--out", "not a folder")
    runs = f"a={ckpt},b={tmp_path / 'missing.pt'}"
    assert eval_cli.main(["--table", "transfer", "--runs", runs, "--out", str(tmp_path)]) == 2
    one_line_error(capsys, "missing.pt")
    assert episodes == []


def test_pipeline_refuses_an_unknown_stop_after_before_any_stage(tmp_path, capsys):
    """Was: --stop-after banana ran every stage."""
    with pytest.raises(SystemExit) as stop:
        pipeline_cli.main(["--preset", "tiny", "--stop-after", "banana", "--out", str(tmp_path / "p")])
    assert stop.value.code == 2 and "banana" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize(
    ("query", "needle"),
    [
        ("friction=-0.5", "'friction' must be >= 0"),
        ("mass=0.1&mass=0.2", "'mass' is given twice"),
        ("mass=abc", "'mass' must be a number, got 'abc'"),
        ("scale=0", "'scale' must be > 0"),
        ("density=nan", "'density' must be > 0"),
        ("colour=red", "unknown property 'colour'"),
    ],
)
def test_mesh_object_properties_are_checked_by_name_and_key(tmp_path, query, needle):
    """Was: friction=-0.5 trained, a duplicated mass was accepted, mass=abc named neither object nor key."""
    box = tmp_path / "box.stl"
    box.write_text("solid x\nendsolid x\n")
    with pytest.raises(ValueError, match="box.stl") as err:
        tacbpm_tasks.get_object(f"{box}?{query}")
    assert needle in str(err.value)


# 7 ------------------------------------------------------------------------------------------------------------
def test_the_readme_says_what_signals_and_sweeps_do(repo_root):
    text = (repo_root / "README.md").read_text()
    section = text[text.index("When things go wrong") :]
    for needle in ("SIGTERM", "Ctrl-C", "130", "143", "--resume", "same second"):
        assert needle in section, needle


# 8 ------------------------------------------------------------------------------------------------------------
def test_the_last_iteration_is_saved_once(run_dir):
    """Was: saved by the loop and again at the end (a run could report a full disk after its checkpoint)."""
    events = [p["iteration"] for t, p in read_messages(run_dir / "log.mcap") if t == "/checkpoints"]
    assert events == [0, 1]


def test_a_read_only_kernel_cache_names_the_variable(tmp_path, monkeypatch):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    monkeypatch.setenv("WARP_CACHE_PATH", str(blocker / "cache"))
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    with pytest.raises(PermissionError, match="WARP_CACHE_PATH="):
        tacbpm_tasks.make_from_cfg(cfg)


def test_a_relative_hand_path_is_taken_from_the_working_directory(tmp_path, monkeypatch, repo_root):
    hand = tacbpm_tasks.default_hand()
    shutil.copy(repo_root / "robots" / "tacbpm_hand" / "hand.xml", tmp_path / "my_hand.xml")
    monkeypatch.chdir(tmp_path)
    spec = tacbpm_tasks.HandSpec(path="my_hand.xml", joint_names=hand.joint_names,
                                 fingertip_bodies=hand.fingertip_bodies)  # fmt: skip
    assert spec.resolved_path() == tmp_path / "my_hand.xml" and Path(spec.path).is_absolute()
    assert hand.resolved_path().is_file()  # the built-in hands still come from the asset root
    with pytest.raises(FileNotFoundError, match="nor"):
        tacbpm_tasks.HandSpec(path="nope.xml", joint_names=hand.joint_names,
                              fingertip_bodies=hand.fingertip_bodies).resolved_path()  # fmt: skip


def test_teacher_errors_name_the_whole_path(run_dir, tmp_path, capsys):
    from tacbpm.cli import distill as distill_cli

    other = tmp_path / "axis"
    argv = ["--task", "AxisRotation", *TINY[2:]]
    assert train(*argv, "--max-iterations", "1", "--log-root", str(other)) == 0
    axis_ckpt = latest_checkpoint(next((other / "AxisRotation").iterdir()))
    teachers = f"{run_dir / 'model_1.pt'},{axis_ckpt}"
    assert distill_cli.main(["--teachers", teachers, "--num-envs", "4", "--device", "cpu", "--log-root",
                             str(tmp_path / "d"), "--max-iterations", "1", "--no-progress"]) == 2  # fmt: skip
    assert str(axis_ckpt) in capsys.readouterr().err


# 9 ------------------------------------------------------------------------------------------------------------
PIPELINE = [sys.executable, "-m", "tacbpm.cli.pipeline", "--preset", "tiny", "--stop-after", "teachers"]


def _start_pipeline(repo_root, out, log):
    """``tacbpm-pipeline`` in its own process group; returns it once its teachers stage trains iteration 0."""
    with open(log / "out.txt", "w") as stdout, open(log / "err.txt", "w") as stderr:
        proc = subprocess.Popen([*PIPELINE, "--out", str(out)], cwd=repo_root, stdout=stdout, stderr=stderr,
                                start_new_session=True)  # fmt: skip
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:  # config.yaml: built, the first iteration starts
        if list(out.glob("runs/InHandAnyPose/*_teachers/config.yaml")):
            time.sleep(0.2)  # inside the training loop (iteration 0 takes seconds here)
            return proc
        time.sleep(0.1)
    proc.kill()
    raise AssertionError(f"the teachers stage did not start: {(log / 'err.txt').read_text()[-2000:]}")


def _orphans(out):
    """Processes still working for the pipeline in ``out`` (its stages name it on their command line)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if str(out).encode() in cmdline.read_bytes():
                found.append(cmdline.parent.name)
        except OSError:  # ended meanwhile
            pass
    return found


COUNTING_CHILD = """
import signal, sys, time
got = []
signal.signal(signal.SIGINT, lambda s, f: got.append(s))
print("ready", flush=True)
time.sleep(1.5)
sys.exit(len(got))
"""
FORWARDING_PARENT = """
import sys
from tacbpm.runners.stop import ForwardedSignals
with ForwardedSignals() as signals:
    sys.exit(signals.run([sys.executable, "-c", sys.argv[1]]))
"""


def test_a_ctrl_c_to_the_group_reaches_a_forwarded_child_once(repo_root):
    """A child that got the terminal's Ctrl-C itself and again from its parent would stop at once, unsaved."""
    proc = subprocess.Popen([sys.executable, "-c", FORWARDING_PARENT, COUNTING_CHILD], cwd=repo_root,
                            stdout=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    assert proc.stdout.readline() == "ready\n"
    os.killpg(proc.pid, signal.SIGINT)  # the parent's group, as the terminal sends it
    assert proc.wait(timeout=30) == 1  # the child's count of SIGINTs, passed on as the parent's exit code


PARALLEL_PARENT = """
import sys, threading
from tacbpm.runners.stop import ForwardedSignals
codes = {}
with ForwardedSignals() as signals:
    def one(name):
        codes[name] = signals.run([sys.executable, "-c", sys.argv[1]], prefix=f"[{name}] ")
    threads = [threading.Thread(target=one, args=(n,)) for n in ("a", "b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
sys.exit(10 * codes["a"] + codes["b"])
"""


def test_a_ctrl_c_to_the_group_reaches_each_of_the_children_running_at_once(repo_root):
    """``tacbpm-pipeline --jobs``: every stage running gets the signal once, and its lines carry its name."""
    cmd = [sys.executable, "-c", PARALLEL_PARENT, COUNTING_CHILD]
    proc = subprocess.Popen(cmd, cwd=repo_root, stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert sorted(proc.stdout.readline() for _ in range(2)) == ["[a] ready\n", "[b] ready\n"]
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=30) == 11  # one SIGINT each (a child's count is its exit code)


def test_sigterm_to_the_pipeline_saves_its_stage_and_a_rerun_continues_it(repo_root, tmp_path):
    """Was: the pipeline died in 0.1 s without a line (rc -15), its stage trained on as an orphan, and
    pipeline.yaml named no run folder, so the rerun started the stage over."""
    out = tmp_path / "p"
    proc = _start_pipeline(repo_root, out, tmp_path)
    os.killpg(proc.pid, signal.SIGTERM)  # to its process group, as `timeout` and a terminal send it
    proc.wait(timeout=300)
    err = (tmp_path / "err.txt").read_text()
    assert proc.returncode == 143, err[-2000:]
    assert "Traceback" not in err and [ln for ln in err.splitlines() if ln.startswith("tacbpm-pipeline")] == [
        "tacbpm-pipeline: stopped by SIGTERM during stage 'teachers'; its checkpoint is saved; "
        "rerun the same command to continue"
    ]
    assert not _orphans(out)
    (run,) = (out / "runs" / "InHandAnyPose").iterdir()
    assert config_io.load_yaml(out / "pipeline.yaml")["runs"]["teachers"] == str(run)
    assert read_checkpoint(run / "model_0.pt")["iter"] == 0  # the iteration in flight, saved
    again = subprocess.run([*PIPELINE, "--out", str(out)], cwd=repo_root, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"resuming {run} from model_0.pt" in again.stdout
    assert list((out / "runs" / "InHandAnyPose").iterdir()) == [run]  # the same folder, continued
    assert config_io.load_yaml(out / "pipeline.yaml")["runs"]["teachers"] == str(run)
    assert read_checkpoint(latest_checkpoint(run))["iter"] == 1


# ~15 s on 2 idle cores, ~35 s busy (SIGTERM to the group, its save, the resume and no orphan are in the default suite)
@pytest.mark.slow
def test_ctrl_c_to_the_pipelines_group_lets_its_stage_save_and_leaves_no_orphan(repo_root, tmp_path):
    """Was: the child got Ctrl-C and was SIGKILLed 0.25 s later, in its save: no checkpoint, or a .tmp."""
    out = tmp_path / "p"
    proc = _start_pipeline(repo_root, out, tmp_path)
    os.killpg(proc.pid, signal.SIGINT)  # as the terminal sends it: to the whole foreground group
    proc.wait(timeout=300)
    err = (tmp_path / "err.txt").read_text()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("tacbpm-pipeline: stopped by SIGINT")
    assert not _orphans(out)
    run = Path(config_io.load_yaml(out / "pipeline.yaml")["runs"]["teachers"])
    assert read_checkpoint(latest_checkpoint(run))["iter"] == 0 and not list(run.glob("*.tmp"))


@pytest.mark.parametrize(
    ("sig", "code"), [(signal.SIGTERM, 143), pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow)]
)
def test_a_signal_during_eval_writes_the_finished_rows_marked_partial(run_dir, repo_root, tmp_path, sig, code):
    """Was: a silent death (rc -15, or -1 for SIGHUP) that lost every finished row of the table."""
    rows = ["sphere_0.5", "sphere_0.6", "sphere_0.7", "sphere_0.8"]
    cmd = [sys.executable, "-m", "tacbpm.cli.eval", "--checkpoint", str(run_dir / "model_1.pt"), "--name", "t"]
    cmd += ["--objects", ",".join(rows), "--episodes", "2", "--num-envs", "2", "--out", str(tmp_path / "res")]
    complete = "object,attempts,success\nsphere_0.5,1000,0.95\n"
    if sig == signal.SIGTERM:  # over a complete table of the same name: kept, the partial one goes beside it
        (tmp_path / "res").mkdir()
        (tmp_path / "res" / "t.csv").write_text(complete)
        (tmp_path / "res" / "t.md").write_text("| complete |\n")
        cmd.append("--overwrite")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(tmp_path / "out.txt", "w") as stdout:
        proc = subprocess.Popen(cmd, cwd=repo_root, env=env, stdout=stdout, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while "sphere_0.5: success" not in (tmp_path / "out.txt").read_text() and time.time() < deadline:
            time.sleep(0.1)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err[-2000:]
    name = signal.Signals(sig).name
    stem = "t.partial" if sig == signal.SIGTERM else "t"
    md, csv_path = tmp_path / "res" / f"{stem}.md", tmp_path / "res" / f"{stem}.csv"
    if sig == signal.SIGTERM:  # was: the complete table replaced by a one-row partial one
        assert (tmp_path / "res" / "t.csv").read_text() == complete and "the complete t.md beside them is kept" in err
    (line,) = err.strip().splitlines()[-1:]
    assert "Traceback" not in err and str(md) in line and str(csv_path) in line and "partial" in line
    done = int(re.search(rf"\*\*Partial\*\*: stopped by {name} after (\d) of 4 rows", md.read_text())[1])
    table = list(csv.DictReader(csv_path.open()))
    assert done in (1, 2) and [r["object"] for r in table] == rows[:done]
    assert all(r["partial"] == f"stopped by {name} after {done} of 4 rows" for r in table)
    assert f"| {rows[0]} |" in md.read_text() and f"| {rows[-1]} |" not in md.read_text()


def test_an_eval_into_a_complete_table_of_the_same_name_is_refused_without_overwrite(run_dir, tmp_path, capsys):
    """Was: a rerun silently replaced the finished table (and a stopped rerun, with its partial one)."""
    from tacbpm.cli import eval as eval_cli

    out = tmp_path / "res"
    out.mkdir()
    (out / "t.csv").write_text("object,attempts,success\nsphere_0.5,1000,0.95\n")
    argv = ["--checkpoint", str(run_dir / "model_1.pt"), "--objects", "sphere_0.5", "--out", str(out), "--name", "t"]
    assert eval_cli.main([*argv, "--episodes", "2", "--num-envs", "2"]) == 2
    err = capsys.readouterr().err
    assert f"{out / 't.csv'} is a complete table already: pass --overwrite" in err and err.count("\n") == 1
    (out / "t.csv").write_text("object,attempts,success,partial\nsphere_0.5,2,0.5,stopped by SIGTERM after 1 of 2\n")
    assert eval_cli.main([*argv, "--episodes", "2", "--num-envs", "2"]) == 0  # a partial one is finished over
    assert "partial" not in (out / "t.csv").read_text().splitlines()[0]


def test_a_hangup_is_a_stop_request_like_sigterm():
    """Was: SIGHUP (a closed terminal or ssh session) killed a run at once; now it saves, as SIGTERM does (the
    subprocess tests of training and evaluation under SIGHUP are marked slow: the path is the same)."""
    from tacbpm.runners.stop import SIGNALS, RunInterrupted, StopRequest, interrupting_signals

    assert signal.SIGHUP in SIGNALS
    with StopRequest() as stop:
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.signum == signal.SIGHUP
    with pytest.raises(RunInterrupted) as stopped, interrupting_signals():
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.1)
    assert stopped.value.exit_code == 129


def test_a_sigterm_repeated_at_once_is_one_stop_request():
    """SLURM/systemd signal every process of a job while tacbpm-pipeline forwards its own: one request, not two."""
    from tacbpm.runners.stop import RunInterrupted, StopRequest

    with StopRequest() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)  # was: RunInterrupted, the iteration in flight lost
        assert stop.signum == signal.SIGTERM
        with pytest.raises(RunInterrupted):  # Ctrl-C after it still stops at once
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)


def _teacher(name, it):
    return {"kind": "ppo", "teacher": name, "iter": it, "config": {}, "signature": {}, "obs_groups": {},
            "actor_cfg": {}, "actor_state_dict": {"w": torch.zeros(2)}}  # fmt: skip


def test_a_teacher_set_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    """Was: SIGKILL during a save left four teachers of one iteration and four of the one before."""
    from tacbpm.files import CheckpointWriteError, atomic_save_set

    names = ["sphere_0.3", "sphere_0.4", "sphere_0.5"]
    atomic_save_set({tmp_path / f"teacher_{n}.pt": _teacher(n, 4) for n in names})
    saved = torch.save

    def save(payload, f):
        if payload["teacher"] == "sphere_0.4":
            raise OSError(28, "No space left on device")
        saved(payload, f)

    monkeypatch.setattr(torch, "save", save)
    with pytest.raises(CheckpointWriteError, match="teacher_sphere_0.4.pt"):
        atomic_save_set({tmp_path / f"teacher_{n}.pt": _teacher(n, 5) for n in names})
    monkeypatch.setattr(torch, "save", saved)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"teacher_{n}.pt" for n in names]  # no .tmp left
    assert {read_checkpoint(tmp_path / f"teacher_{n}.pt")["iter"] for n in names} == {4}  # the old set, whole


def test_distillation_refuses_teachers_of_different_iterations(tmp_path):
    from tacbpm.runners.teachers import find_teacher_checkpoints

    for name, it in (("sphere_0.3", 7), ("sphere_0.4", 7), ("sphere_0.5", 6)):
        torch.save(_teacher(name, it), tmp_path / f"teacher_{name}.pt")
    assert len(find_teacher_checkpoints(str(tmp_path))) == 3  # a folder gathered from several runs (the zoo's)
    (tmp_path / "config.yaml").write_text("task: InHandAnyPose\n")  # one run's folder: its saves are one set
    with pytest.raises(
        ValueError, match=r"different iterations \(teacher_sphere_0.3.pt 7, .*teacher_sphere_0.5.pt 6\)"
    ):
        find_teacher_checkpoints(str(tmp_path))
    torch.save(_teacher("sphere_0.5", 7), tmp_path / "teacher_sphere_0.5.pt")
    assert [o for o, _ in find_teacher_checkpoints(str(tmp_path))] == ["sphere_0.3", "sphere_0.4", "sphere_0.5"]
