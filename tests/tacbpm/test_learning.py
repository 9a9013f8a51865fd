"""Learning on CPU (slow: about 30 minutes on 2 cores; run with ``pytest -m slow``).

A sphere_0.5 teacher (the ``teacher_sphere`` preset's recipe) with the goal curriculum capped at 0.6 rad
(goals 0.3-0.6 rad away, 0.2 rad tolerance) on 64 worlds, goals continuing past success as in every training
run, must end well above a random policy's success rate, both measured one goal per attempt as the evaluation
protocol does (deterministic policy, 128 attempts from a fixed seed, the 100-step cap).
"""

import subprocess
import sys

import pytest
import torch

import tacbpm_tasks
from tacbpm.checkpoints import latest_checkpoint
from tacbpm.config_io import env_cfg_from_dict
from tacbpm.eval.policy import checkpoint_config, load_policy
from tacbpm.eval.protocol import evaluate
from tacbpm.runners.checkpoint import env_signature

ATTEMPTS = 128


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_sphere_teacher_learns_on_cpu(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.train",
        "--preset",
        "teacher_sphere",  # the GPU teacher's recipe (rewards x 0.01 for the learner, njmax 256)
        "--object",
        "sphere_0.5",
        "--num-envs",
        "64",
        "--seed",
        "0",
        "--max-iterations",
        "2000",
        "--agent.max-wall-time",
        "1500",
        "--env.curriculum.start-angle",
        "0.6",
        "--env.curriculum.max-angle",
        "0.6",
        "--log-root",
        str(tmp_path),
        "--no-progress",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    (run_dir,) = (tmp_path / "InHandAnyPose").iterdir()
    ckpt = latest_checkpoint(run_dir)
    cfg = env_cfg_from_dict(checkpoint_config(ckpt)["env"], what="run config")
    cfg.scene.num_envs, cfg.scene.seed = 64, 123
    # the protocol's one goal per attempt (100-step cap), but with the training's small goals (0.3-0.6 rad)
    cfg.termination.continue_after_success = False
    cfg.termination.episode_length = cfg.termination.goal_timeout

    env = tacbpm_tasks.make_from_cfg(cfg)
    policy, _ = load_policy(ckpt, env.get_observations(), env_signature(env), env.device)
    trained = evaluate(env, policy, ATTEMPTS).summary()

    env = tacbpm_tasks.make_from_cfg(cfg)
    g = torch.Generator().manual_seed(0)
    random = evaluate(env, lambda obs: torch.rand(64, env.num_actions, generator=g) * 2 - 1, ATTEMPTS).summary()
    print(
        f"\nsuccess after {ckpt.name}: trained {trained['success']:.3f} "
        f"[{trained['success_wilson_low']:.3f}, {trained['success_wilson_high']:.3f}], "
        f"random {random['success']:.3f}; drop trained {trained['drop']:.3f}, random {random['drop']:.3f}"
    )
    assert trained["success"] >= 2 * random["success"]
    assert trained["success"] >= random["success"] + 0.08
    assert trained["drop"] < random["drop"] / 2
