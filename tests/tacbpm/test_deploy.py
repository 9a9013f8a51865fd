"""Deployment: ONNX parity with the PyTorch policy, tactile parity with the Warp kernel, runtime safety, calibration."""

import csv
import subprocess
import sys

import numpy as np
import pytest
import torch
import warp as wp

import tacbpm_tasks
from tacbpm.config import AgentCfg
from tacbpm.config_io import to_plain
from tacbpm.deploy import Calibration, DeployRuntime, FrameError, TactileFilter, fit_servo_gains, fit_tactile
from tacbpm.deploy.calibration import simulate_servo
from tacbpm.eval.policy import load_policy
from tacbpm.runners import PpoRunner
from tacbpm.runners.checkpoint import env_signature
from tacbpm.runners.variants import build_downstream
from tacbpm_tasks.sim.tactile import advance_counter_kernel, tactile_update_kernel


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A main-variant policy (untrained, random decoder weights) saved as a checkpoint and exported."""
    from test_residual_latent import make_bundle  # beside this file, which pytest puts on the path

    tmp = tmp_path_factory.mktemp("deploy")
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=2, seed=4, play=True)
    prior = make_bundle(env, tmp / "prior.pt")
    agent = AgentCfg(actor_hidden_dims=(64, 64), critic_hidden_dims=(64, 64))
    run_env, cfg, _ = build_downstream("main", env, agent, prior=str(prior), pretrained=None)
    runner = PpoRunner(
        run_env,
        cfg,
        log_dir=None,
        progress=False,
        run_config={"env": __import__("tacbpm.cli._run", fromlist=["to_plain"]).to_plain(env.cfg), "variant": "main"},
    )
    with torch.no_grad():  # make the Δz head non-trivial so the whole graph matters
        for p in runner.alg.get_policy().policy.parameters():
            p.add_(0.05 * torch.randn_like(p))
    runner.current_learning_iteration = 1
    ckpt = tmp / "model_0.pt"
    runner.save(str(ckpt))
    out = tmp / "policy.onnx"
    run = subprocess.run(
        [sys.executable, "-m", "tacbpm.cli.export", "--checkpoint", str(ckpt), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return env, ckpt, out


def test_onnx_matches_the_pytorch_policy_on_simulation_frames(exported):
    import onnxruntime as ort

    env, ckpt, onnx_path = exported
    policy, _ = load_policy(ckpt, env.get_observations(), env_signature(env), "cpu")
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    H = env.cfg.observation.history
    hist = {k: [] for k in ("joint_pos", "prev_targets", "pad_force", "pad_position")}

    def push():
        frame = {
            "joint_pos": env.joint_pos,
            "prev_targets": env.joint_target,
            "pad_force": env.scene.tactile_force,
            "pad_position": env.scene.tactile_position,
        }
        for k, v in frame.items():
            hist[k] = [*(hist[k] or [v.clone()] * H)[1:], v.clone()]

    obs = env.get_observations()
    push()
    worst = 0.0
    for _ in range(15):
        feeds = {k: torch.stack(v, 1).numpy() for k, v in hist.items()}
        feeds["goal"] = obs["goal"].numpy()
        target_onnx = sess.run(["target"], feeds)[0]
        with torch.inference_mode():
            obs, _, dones, _ = env.step(policy(obs))
        if dones.any():
            break
        worst = max(worst, float(np.abs(target_onnx - env.joint_target.numpy()).max()))
        push()
    assert worst <= 1e-5


def test_runtime_tactile_processing_equals_the_warp_kernel():
    rng = np.random.default_rng(0)
    n_pad, steps = 5, 40
    filt = TactileFilter(n_pad, smoothing=0.5, threshold=0.1)
    state_f, state_p = wp.zeros(n_pad, dtype=float), wp.zeros(n_pad, dtype=wp.vec3)
    out_f, out_p = wp.zeros(n_pad, dtype=float), wp.zeros(n_pad, dtype=wp.vec3)
    counter = wp.zeros(1, dtype=wp.int32)
    ident = wp.array(np.tile([0, 0, 0, 0, 0, 0, 1.0], (n_pad, 1)).astype(np.float32), dtype=wp.transform)
    for _ in range(steps):
        touching = rng.random(n_pad) < 0.6
        force = np.where(touching, rng.uniform(0.02, 3.0, n_pad), 0.0).astype(np.float32)
        point = np.where(touching[:, None], rng.normal(0, 0.01, (n_pad, 3)), 0.0).astype(np.float32)
        normal = np.zeros((n_pad, 1, 3), np.float32)
        normal[:, 0, 2] = force
        wp.launch(
            tactile_update_kernel,
            dim=n_pad,
            inputs=[
                wp.array(normal, dtype=wp.vec3),
                wp.zeros((n_pad, 1), dtype=wp.vec3),
                wp.array(point[:, None], dtype=wp.vec3),
                ident,
                wp.array(np.arange(n_pad, dtype=np.int32)),
                ident,
                wp.ones(n_pad, dtype=float),
                counter,
                0.5,
                0.1,
                0.0,
                0.0,
                0.0,
                0.0,
                0,
            ],
            outputs=[state_f, state_p, out_f, out_p],
        )
        wp.launch(advance_counter_kernel, dim=1, inputs=[counter])
        f, p = filt.update(force, point)
        assert np.allclose(f, out_f.numpy(), atol=1e-6)
        assert np.allclose(p, out_p.numpy(), atol=1e-6)


def test_runtime_rejects_bad_frames_and_holds_the_last_safe_target(exported):
    env, _, onnx_path = exported
    rt = DeployRuntime(onnx_path)
    q = env.joint_pos[0].numpy()
    rt.reset(q, env.joint_target[0].numpy())
    good = rt.step(q, np.zeros(5), np.zeros((5, 3)), np.array([0, 0, 0, 1.0]))
    assert good.shape == (22,) and np.isfinite(good).all()
    with pytest.raises(FrameError, match="joint_pos has shape \\(21,\\)"):
        rt.step(q[:21], np.zeros(5), np.zeros((5, 3)), np.array([0, 0, 0, 1.0]))
    with pytest.raises(FrameError, match="pad_force has non-finite"):
        rt.step(q, np.array([0, np.nan, 0, 0, 0]), np.zeros((5, 3)), np.array([0, 0, 0, 1.0]))
    assert np.array_equal(rt.last_target, good)
    frames = iter([(q, np.zeros(5), np.zeros((5, 3))), (q * np.nan, np.zeros(5), np.zeros((5, 3)))])
    sent, errors = [], []
    rt.run(
        read_sensors=lambda: next(frames),
        write_targets=sent.append,
        goal=lambda: np.array([0, 0, 0, 1.0]),
        rate_hz=1000,
        max_steps=2,
        on_error=errors.append,
    )
    assert len(sent) == 2 and np.array_equal(sent[1], sent[0]) and len(errors) == 1
    assert rt.meta["joint_names"][0] == "thumb_cmc_flex" and rt.meta["history"] == 3


def _poisoned(path, out, section, key, value, env):
    """A copy of checkpoint ``path`` with three values of tensor ``payload[section][key]`` set to ``value``."""
    payload = torch.load(path, weights_only=False)
    payload[section][key].view(-1)[:3] = value
    if "meta" in payload:  # a bundle: the run config tacbpm-distill stores in it
        payload["meta"].setdefault("config", {"env": to_plain(env.cfg)})
    torch.save(payload, out)
    return out


@pytest.mark.parametrize(
    ("kind", "section", "key", "value"),
    [
        ("policy", "actor_state_dict", "decoder.0.weight", float("nan")),  # a diverged run's weights
        ("policy", "actor_state_dict", "normalizer._var", float("inf")),  # its state normalizer
        ("bundle", "state_dict", "normalizer._mean", float("nan")),  # a prior bundle (prior-mean graph)
        ("bundle", "state_dict", "prior.4.bias", float("-inf")),
    ],
)
def test_export_refuses_non_finite_weights_in_one_line(exported, tmp_path, capsys, kind, section, key, value):
    from tacbpm.cli import export as export_cli

    env, ckpt, _ = exported
    source = ckpt if kind == "policy" else ckpt.parent / "prior.pt"
    bad = _poisoned(source, tmp_path / f"diverged_{kind}.pt", section, key, value, env)
    out = tmp_path / "policy.onnx"
    capsys.readouterr()
    assert export_cli.main(["--checkpoint", str(bad), "--out", str(out)]) == 2  # was: exit 0 and a NaN graph
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tacbpm-export: error: "), err
    assert str(bad) in err[0] and key in err[0] and "non-finite" in err[0], err[0]
    assert not out.exists()


def test_runtime_never_sends_a_non_finite_policy_output(exported, tmp_path, caplog):
    """A graph that returns NaN (np.clip keeps it): the frame is dropped, the state kept, the last target held."""
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    from tacbpm.deploy.runtime import PolicyOutputError

    env, _, onnx_path = exported
    model = onnx.load(str(onnx_path))
    for init in model.graph.initializer:  # every weight matrix of the graph
        weights = numpy_helper.to_array(init)
        if weights.ndim == 2 and weights.dtype == np.float32:
            init.CopyFrom(numpy_helper.from_array(np.full_like(weights, np.nan), init.name))
    onnx.save(model, str(tmp_path / "nan.onnx"))
    rt = DeployRuntime(onnx_path)
    q, u, goal = env.joint_pos[0].numpy(), env.joint_target[0].numpy(), np.array([0, 0, 0, 1.0])
    rt.reset(q, u)
    touch = (np.full(5, 0.5), np.full((5, 3), 0.004))
    good = rt.step(q, *touch, goal)
    rt.session = ort.InferenceSession(str(tmp_path / "nan.onnx"), providers=["CPUExecutionProvider"])
    hist = {k: v.copy() for k, v in rt._hist.items()}
    force, position = rt.tactile.force_state.copy(), rt.tactile.position_state.copy()
    with pytest.raises(PolicyOutputError, match="non-finite target") as err:
        rt.step(q + 0.01, *touch, goal)
    assert isinstance(err.value, FrameError)
    assert np.array_equal(rt.last_target, good)
    assert all(np.array_equal(rt._hist[k], v) for k, v in hist.items())  # no frame of it entered the history
    assert np.array_equal(rt.tactile.force_state, force) and np.array_equal(rt.tactile.position_state, position)
    sent, errors = [], []
    with caplog.at_level("WARNING", logger="tacbpm.deploy.runtime"):
        rt.run(
            read_sensors=lambda: (q, *touch),
            write_targets=sent.append,
            goal=lambda: goal,
            rate_hz=1000,
            max_steps=3,
            on_error=errors.append,
        )
    assert len(sent) == 3 and all(np.array_equal(t, good) for t in sent)
    assert len(errors) == 3 and all(isinstance(e, PolicyOutputError) for e in errors)
    warnings = [r for r in caplog.records if "holding the last safe target" in r.getMessage()]
    assert len(warnings) == 1  # the first one is logged, the rest go to on_error only


def test_servo_and_tactile_calibration_recover_known_values(tmp_path):
    t = np.arange(0, 3.0, 0.005)
    commanded = 0.5 + 0.3 * np.sin(2 * np.pi * 1.0 * t)
    measured = simulate_servo(commanded, 0.005, kp=4.0, kd=0.15, inertia=0.004, torque_limit=1.2, q0=0.5)
    with open(tmp_path / "servo.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "joint", "commanded", "measured"])
        w.writerows([[ti, "index_pip", c, m] for ti, c, m in zip(t, commanded, measured, strict=True)])
    fit = fit_servo_gains(tmp_path / "servo.csv", inertia={"index_pip": 0.004}, torque_limit={"index_pip": 1.2})
    assert fit["index_pip"]["kp"] == pytest.approx(4.0, rel=0.05)
    assert fit["index_pip"]["kd"] == pytest.approx(0.15, rel=0.1)
    rng = np.random.default_rng(1)
    with open(tmp_path / "presses.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["pad", "raw_force", "force", "raw_x", "raw_y", "raw_z", "x", "y", "z"])
        for pad in range(5):
            for _ in range(8):
                raw, pt = rng.uniform(10, 500), rng.uniform(-100, 100, 3)
                w.writerow([pad, raw, 0.01 * raw - 0.05, *pt, *(pt * 1e-4 + [0.001, 0, 0.009])])
    maps = fit_tactile(tmp_path / "presses.csv")
    assert maps[2]["force_gain"] == pytest.approx(0.01, rel=1e-6)
    cal = Calibration(servo=fit, tactile_maps=maps)
    cal.save(tmp_path / "calibration.yaml")
    loaded = Calibration.load(tmp_path / "calibration.yaml")
    force, point = loaded.tactile(np.array([100.0, 0, 0, 0, 0]), np.full((5, 3), 50.0))
    assert force[0] == pytest.approx(0.95, abs=1e-4) and force[1] == 0.0
    assert point[0] == pytest.approx([0.006, 0.005, 0.014], abs=1e-5)
    # simulation loads the servo part
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", num_envs=1)
    cfg.calibration = str(tmp_path / "calibration.yaml")
    env = tacbpm_tasks.make_from_cfg(cfg)
    j = env.hand.joint_names.index("index_pip")
    assert env._joint_ke[0, j].item() == pytest.approx(fit["index_pip"]["kp"], rel=1e-6)


@pytest.mark.parametrize("delays", [None, {"obs_delay": [1, 3], "tactile_delay": [0, 2]}])
def test_dry_run_from_a_recorded_rollout_reproduces_the_simulated_targets(exported, tmp_path, delays):
    """With observation and tactile delays the runtime is fed the frames as late as the policy read them (the
    rollout keeps each world's delays)."""
    import socket

    _, ckpt, onnx_path = exported
    if delays is not None:  # the same policy, its env config with the delays on
        payload = torch.load(ckpt, weights_only=False)
        payload["config"]["env"]["randomization"].update(delays)
        ckpt = tmp_path / "model_0.pt"
        torch.save(payload, ckpt)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rollout = tmp_path / "rollout.mcap"
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.play",
        "--checkpoint",
        str(ckpt),
        "--object",
        "sphere_0.5",
        "--headless",
        "--steps",
        "12",
        "--record",
        str(rollout),
        "--no-realtime",
        "--port",
        str(port),
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    ours, recorded = DeployRuntime(onnx_path).dry_run(rollout)
    assert len(ours) >= 5 and ours.shape == recorded.shape
    assert np.abs(ours - recorded).max() <= 1e-5
    if delays is not None:  # the runtime fed the frames undelayed would not reproduce them
        from tacbpm.logging.rollout import read_rollout

        steps = read_rollout(rollout)[1]
        assert np.asarray(steps[0]["delays"])[0, 0] in (1, 2, 3)
        for step in steps:
            step.pop("delays")
        undelayed = tmp_path / "undelayed.mcap"
        from tacbpm.logging.rollout import RolloutWriter

        config, _, episodes = read_rollout(rollout)
        writer = RolloutWriter(undelayed, config)
        for step in steps:
            writer.step(step.pop("step"), step.pop("time"), **step)
        for e in episodes:
            writer.episode(e["step"], e["world"], success=e["success"], drop=e["drop"], length=e["length"])
        writer.close()
        ours, recorded = DeployRuntime(onnx_path).dry_run(undelayed)
        assert np.abs(ours - recorded).max() > 1e-3


def test_export_on_a_full_disk_names_the_graph_and_leaves_no_partial_file(exported, tmp_path, capsys, monkeypatch):
    import errno

    from tacbpm.cli import export as export_cli

    _, ckpt, _ = exported
    real_export = torch.onnx.export

    def full_disk(module, args, f, *a, **k):
        real_export(module, args, f, *a, **k)
        with open(f, "r+b") as half:
            half.truncate(0)  # what reached the disk: nothing
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch.onnx, "export", full_disk)
    out = tmp_path / "deploy" / "policy.onnx"
    capsys.readouterr()
    assert export_cli.main(["--checkpoint", str(ckpt), "--out", str(out)]) == 2  # was: a 0-byte policy.onnx
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "disk full at" in err[0], err
    assert list(out.parent.iterdir()) == []


@pytest.mark.parametrize("device", ["cpu", "cuda:0"])
def test_export_builds_its_one_world_env_on_the_device_asked_for(exported, tmp_path, monkeypatch, device):
    """The GPU bundle's Warp has no CPU compiler (the H200 smoke's export failed in the env's first kernel):
    ``--device`` puts the env that gives the graph its shapes and limits where Warp can compile."""
    import tacbpm_tasks
    from tacbpm.cli import export as export_cli

    _, ckpt, _ = exported
    asked = []
    real_make = tacbpm_tasks.make_from_cfg

    def make_from_cfg(cfg):
        asked.append((cfg.scene.device, cfg.scene.num_envs))
        if cfg.scene.device != "cpu":
            raise RuntimeError("no CUDA here")  # the device reached the env; nothing to build on this machine
        return real_make(cfg)

    monkeypatch.setattr(tacbpm_tasks, "make_from_cfg", make_from_cfg)
    out = tmp_path / "policy.onnx"
    if device == "cpu":
        assert export_cli.main(["--checkpoint", str(ckpt), "--out", str(out), "--device", device]) == 0
        assert out.is_file()
    else:
        with pytest.raises(RuntimeError, match="no CUDA here"):
            export_cli.main(["--checkpoint", str(ckpt), "--out", str(out), "--device", device])
    assert asked == [(device, 1)]


def test_a_rollout_recorded_with_an_action_delay_is_refused_by_name(exported, tmp_path):
    """The runtime sends each target at once: its targets cannot equal those of a simulation whose actions came late."""
    from tacbpm.logging.rollout import RolloutWriter

    env, _, onnx_path = exported
    snap = {k: v.cpu().numpy() for k, v in env.snapshot().items()}
    writer = RolloutWriter(tmp_path / "late.mcap", {"joint_coords": env.hand_coords.tolist()})
    for step in range(3):
        writer.step(step, 0.05 * step, **snap, delays=np.array([[0, 0, 0, 1]] * env.num_envs))
    writer.close()
    with pytest.raises(ValueError, match="recorded with an action delay of 1 steps"):
        DeployRuntime(onnx_path).dry_run(tmp_path / "late.mcap")
