"""tacbpm-train on CPU: smoke runs, resume, eight teachers, crash recovery, bad flags, seeds."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tacbpm.checkpoints import latest_checkpoint, pack_layers, split_checkpoint
from tacbpm.logging import read_run_scalars, read_scalars

SMALL = ["--task", "InHandAnyPose", "--object", "sphere_0.5", "--device", "cpu", "--no-progress"]


def train(tmp_path, *args, check=True, **kw):
    cmd = [sys.executable, "-m", "tacbpm.cli.train", "--log-root", str(tmp_path / "runs"), *args]
    run = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if check:
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    return run


def only_run(tmp_path):
    (run,) = (tmp_path / "runs" / "InHandAnyPose").iterdir()
    return run


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("smoke")
    train(tmp, *SMALL, "--num-envs", "8", "--max-iterations", "2")
    return only_run(tmp)


def test_smoke_run_writes_config_checkpoint_and_mcap(smoke_run):
    assert (smoke_run / "config.yaml").is_file()
    assert latest_checkpoint(smoke_run).name == "model_1.pt"
    scalars = read_scalars(smoke_run / "log.mcap")
    for tag in (
        "Loss/surrogate",
        "Loss/value",
        "Loss/learning_rate",
        "Policy/mean_std",
        "Perf/total_fps",
        "Perf/env_steps",
    ):
        assert sorted(scalars[tag]) == [0, 1], tag
    assert scalars["Perf/env_steps"] == {0: 128.0, 1: 256.0}  # 8 envs x 16 steps per iteration
    ckpt = torch.load(smoke_run / "model_1.pt", weights_only=False)
    for key in (
        "actor_state_dict",
        "critic_state_dict",
        "optimizer_state_dict",
        "rng",
        "config",
        "signature",
        "env_state",
    ):
        assert key in ckpt
    assert ckpt["iter"] == 1 and ckpt["signature"]["obs_dims"]["student"] == 192
    assert "obs_normalizer._mean" in ckpt["actor_state_dict"]


def test_resume_continues_with_the_next_iteration(smoke_run, tmp_path):
    import shutil

    run = tmp_path / "resumed"
    shutil.copytree(smoke_run, run)
    train(tmp_path, "--resume", str(run), "--max-iterations", "3")
    assert latest_checkpoint(run).name == "model_2.pt"
    second = read_scalars(run / "log.1.mcap")
    assert sorted(second["Loss/surrogate"]) == [2]  # iteration 1 is not repeated
    assert second["Perf/env_steps"] == {2: 384.0}
    assert sorted(read_run_scalars(run)["Loss/surrogate"]) == [0, 1, 2]


def test_eight_teachers_in_one_simulation(tmp_path):
    train(
        tmp_path,
        "--teachers",
        "spheres",
        "--num-envs",
        "16",
        "--max-iterations",
        "2",
        "--device",
        "cpu",
        "--no-progress",
    )
    run = only_run(tmp_path)
    names = [f"sphere_{s / 10:.1f}" for s in range(3, 11)]
    scalars = read_scalars(run / "log.mcap")
    for name in names:
        assert (run / f"teacher_{name}.pt").is_file()
        assert sorted(scalars[f"Teacher/{name}/Loss/surrogate"]) == [0, 1]
    # teachers are separate networks, each loadable on its own into a single-object environment
    import tacbpm_tasks
    from tacbpm.config import AgentCfg, ppo_train_dict
    from tacbpm.runners import PpoRunner

    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.7", num_envs=2)
    runner = PpoRunner(env, ppo_train_dict(AgentCfg(), env), log_dir=None, progress=False)
    runner.load(str(run / "teacher_sphere_0.7.pt"), resume=False)
    a = torch.load(run / "teacher_sphere_0.3.pt", weights_only=False)["actor_state_dict"]
    b = torch.load(run / "teacher_sphere_0.7.pt", weights_only=False)["actor_state_dict"]
    assert not torch.equal(a["mlp.0.weight"], b["mlp.0.weight"])
    # any saved iteration's teachers, as slim files (tools/zoo.py teachers): the same actors, packed (int8 layers)
    (ckpt,) = run.glob("model_*.pt")
    done = subprocess.run(
        [sys.executable, "tools/zoo.py", "teachers", str(ckpt), str(tmp_path / "slim")],
        cwd=Path(__file__).resolve().parents[2],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    for name in names:
        slim = torch.load(tmp_path / "slim" / f"teacher_{name}.pt", weights_only=False)
        full = torch.load(run / f"teacher_{name}.pt", weights_only=False)
        assert slim["teacher"] == name and "critic_state_dict" not in slim
        for key, value in pack_layers(full["actor_state_dict"]).items():
            assert torch.equal(slim["actor_state_dict"][key], value), key
    with pytest.raises(ValueError, match="not a batched multi-teacher checkpoint"):
        split_checkpoint(torch.load(run / "teacher_sphere_0.7.pt", weights_only=False))


def test_killed_run_leaves_readable_log_and_resumable_checkpoint(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.train",
        "--log-root",
        str(tmp_path / "runs"),
        *SMALL,
        "--num-envs",
        "8",
        "--max-iterations",
        "500",
        "--agent.save-interval",
        "1",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline:
        runs = list((tmp_path / "runs" / "InHandAnyPose").glob("*/model_2.pt"))
        if runs:
            break
        time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert runs, "training made no progress"
    run = runs[0].parent
    scalars = read_scalars(run / "log.mcap")  # no footer: read with the non-seeking reader
    assert len(scalars["Loss/surrogate"]) >= 3
    latest = int(latest_checkpoint(run).stem.split("_")[1])
    assert not list(run.glob("*.tmp"))  # atomic writes: no half-written checkpoint left behind
    train(tmp_path, "--resume", str(run), "--max-iterations", str(latest + 2))
    assert latest_checkpoint(run).name == f"model_{latest + 1}.pt"


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--agent.learnin-rate", "1e-3"], "learnin"),
        (["--agent.learning-rate", "fast"], "fast"),
        (["--agent.mini-batch-size", "100000"], "agent.mini_batch_size"),
        (["--num-envs", "0"], "scene.num_envs"),
        (["--teachers", "spheres", "--num-envs", "12"], "multiple of the 8 teachers"),
        (["--object", "donut"], "unknown object 'donut'"),
        (["--task", "Spin"], "unknown task 'Spin'"),
        (["--preset", "nope"], "preset 'nope' not found"),
    ],
)
def test_bad_flags_are_rejected_naming_the_problem(tmp_path, capsys, flags, message):
    from tacbpm.cli.train import main

    try:
        code = main(["--num-envs", "8", "--max-iterations", "1", "--log-root", str(tmp_path), *flags])
    except SystemExit as exit_:  # tyro's own errors (unknown flags, wrong types)
        code = exit_.code
    assert code != 0
    out = capsys.readouterr()
    assert message in out.err + out.out
    assert not (tmp_path / "InHandAnyPose").exists()  # nothing was started


def test_same_seed_same_first_iteration(tmp_path):
    from tacbpm.cli import train as train_cli

    losses = []
    for k, seed in enumerate(("3", "3", "4")):
        out = tmp_path / str(k)
        if k == 0:  # a fresh process, then two more runs in this one: seeding covers every stream either way
            train(out, *SMALL, "--num-envs", "8", "--max-iterations", "1", "--seed", seed)
        else:
            argv = [*SMALL, "--num-envs", "8", "--max-iterations", "1", "--seed", seed, "--log-root", str(out / "runs")]
            assert train_cli.main(argv) == 0
        s = read_scalars(only_run(out) / "log.mcap")
        losses.append((s["Loss/surrogate"][0], s["Loss/value"][0]))
    assert losses[0] == losses[1]
    assert losses[0] != losses[2]


def test_checkpoint_of_another_hand_is_rejected(smoke_run):
    import tacbpm_tasks
    from tacbpm.config import AgentCfg, ppo_train_dict
    from tacbpm.runners import PpoRunner
    from tests.tacbpm_tasks.test_tactile_physics import BOX_HAND

    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=2, robot=BOX_HAND)
    agent = AgentCfg()
    runner = PpoRunner(env, ppo_train_dict(agent, env), log_dir=None, progress=False)
    with pytest.raises(ValueError, match="has 22 actions, the environment 5"):
        runner.load(str(smoke_run / "model_1.pt"))


os.environ.setdefault("PYTHONUNBUFFERED", "1")


@pytest.mark.slow
def test_compiled_networks_train_and_save_plain_weights(tmp_path):
    """agent.torch_compile_mode (rsl_rl's torch.compile): trains, and the checkpoint loads without compiling."""
    train(tmp_path, *SMALL, "--num-envs", "4", "--max-iterations", "2", "--agent.torch-compile-mode", "default")
    payload = torch.load(latest_checkpoint(only_run(tmp_path)), weights_only=False)
    assert payload["config"]["agent"]["torch_compile_mode"] == "default"
    assert not any(k.startswith("_orig_mod") for k in payload["actor_state_dict"])
