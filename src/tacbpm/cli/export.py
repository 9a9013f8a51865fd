"""``tacbpm-export`` and ``tacbpm-calibrate``: a deployable ONNX policy, and sim-to-real calibration files.

    tacbpm-export --checkpoint runs/.../model_999.pt --out policy.onnx
    tacbpm-export --checkpoint runs/.../model_999.pt --device cuda:0   # a Warp without its CPU compiler
    tacbpm-calibrate --kind servo --csv sinusoids.csv --out calibration.yaml
    tacbpm-calibrate tactile --csv presses.csv --out calibration.yaml      # adds to an existing file

The exported graph takes the raw frame history (see ``tacbpm.deploy.export``) and returns the 22 joint
targets; ``tacbpm.deploy.DeployRuntime`` runs it at 20 Hz. Its metadata holds the joint order, limits,
control rate and tactile settings.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from tacbpm import zoo
from tacbpm.cli._run import USER_ERRORS
from tacbpm.config_io import env_cfg_from_dict, to_plain


@dataclass(kw_only=True)
class ExportArgs:
    """Export a policy to ONNX."""

    checkpoint: str
    """Downstream policy checkpoint (student + goal inputs) or prior bundle (prior mean)."""
    out: str = "policy.onnx"
    """Output file."""
    device: str = "cpu"
    """Device of the one-world env that gives the graph its input shapes and joint limits (``cuda:0`` on a
    machine whose Warp cannot compile CPU kernels); the exported graph is the same either way."""


EXPORTABLE_TASKS = ("InHandAnyPose", "AxisRotation")
"""Tasks whose state the deploy runtime builds from hand frames alone (GraspAnyPose also needs the palm
pose and object keypoints from an external pose estimate: not part of the ONNX interface yet)."""


def export(args: ExportArgs) -> Path:
    """Write the ONNX file; returns its path."""
    import tacbpm_tasks
    from tacbpm.deploy.export import build_exported, export_onnx
    from tacbpm.eval.policy import checkpoint_config
    from tacbpm.runners.checkpoint import env_signature

    cfg = env_cfg_from_dict(checkpoint_config(args.checkpoint)["env"], what=f"{args.checkpoint} env config")
    if cfg.task not in EXPORTABLE_TASKS:
        raise ValueError(
            f"{args.checkpoint} is a {cfg.task} policy; the ONNX frame interface covers the in-hand tasks "
            f"({', '.join(EXPORTABLE_TASKS)}): joint positions, targets, pad readings and the goal"
        )
    cfg.scene.num_envs, cfg.scene.device = 1, args.device
    env = tacbpm_tasks.make_from_cfg(cfg)
    obs = env.get_observations().to("cpu")  # the graph is built and traced on the CPU, whatever the env's device
    lower, upper = env.lower.cpu(), env.upper.cpu()
    module = build_exported(
        args.checkpoint,
        obs,
        env_signature(env),
        lower=lower,
        upper=upper,
        ema=cfg.action.ema,
        taxel_grid=env.taxel_grid,
    )
    meta = {
        "task": cfg.task,
        "checkpoint": str(args.checkpoint),
        "joint_names": list(env.hand.joint_names),
        "pad_names": list(env.hand.fingertip_bodies),
        "lower": lower.tolist(),
        "upper": upper.tolist(),
        "ema": cfg.action.ema,
        "history": cfg.observation.history,
        "goal_dim": int(obs["goal"].shape[-1]),
        "goal": "relative rotation object->goal, palm frame, quaternion (x, y, z, w), w >= 0"
        if cfg.task == "InHandAnyPose"
        else "commanded rotation axis, palm frame, unit vector",
        "control_dt": cfg.sim.control_dt,
        "tactile_smoothing": cfg.tactile.smoothing,
        "tactile_threshold": cfg.tactile.threshold,
        "units": {"joint_pos": "rad", "pad_force": "N", "pad_position": "m, pad frame"},
    }
    if module.taxel_grid is not None:
        meta["taxels"] = {"grid": list(module.taxel_grid), **to_plain(cfg.tactile.taxels)}
        meta["units"]["taxels"] = "N per taxel: pressure, shear along the grid's rows and columns (pad frame)"
    path = export_onnx(
        module,
        args.out,
        history=cfg.observation.history,
        num_joints=env.num_actions,
        num_pads=env.num_pads,
        goal_dim=meta["goal_dim"],
        metadata=meta,
    )
    print(
        f"wrote {path}: {len(meta['joint_names'])} joints, {cfg.observation.history}-frame history, "
        f"{1 / cfg.sim.control_dt:.0f} Hz"
    )
    return path


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-export``."""
    args = tyro.cli(ExportArgs, prog="tacbpm-export", args=sys.argv[1:] if argv is None else argv, description=__doc__)
    try:
        args.checkpoint = zoo.resolve(args.checkpoint)
        export(args)
    except USER_ERRORS as err:
        print(f"tacbpm-export: error: {err}", file=sys.stderr)
        return 2
    return 0


@dataclass(kw_only=True)
class CalibrateArgs:
    """Fit servo gains or tactile maps from measurements."""

    kind: Literal["servo", "tactile"]
    """What to calibrate."""
    csv: str
    """Measurements (columns in tacbpm.deploy.calibration)."""
    out: str = "calibration.yaml"
    """Calibration file (updated in place if it exists)."""


def calibrate_main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-calibrate``."""
    import tacbpm_tasks
    from tacbpm.deploy.calibration import Calibration, fit_servo_gains, fit_tactile

    args = tyro.cli(
        CalibrateArgs, prog="tacbpm-calibrate", args=sys.argv[1:] if argv is None else argv, description=__doc__
    )
    try:
        cal = Calibration.load(args.out) if Path(args.out).exists() else Calibration()
        if args.kind == "servo":
            env = tacbpm_tasks.make("InHandAnyPose", num_envs=1)
            names = env.hand.joint_names
            inertia = dict(zip(names, _effective_inertia(env), strict=True))
            limit = dict(zip(names, env.effort_limit.tolist(), strict=True))
            cal.servo.update(fit_servo_gains(args.csv, inertia=inertia, torque_limit=limit))
        else:
            cal.tactile_maps.update(fit_tactile(args.csv))
        cal.save(args.out)
    except USER_ERRORS as err:
        print(f"tacbpm-calibrate: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


def _effective_inertia(env: object) -> list[float]:
    """Rotor armature per joint [kg·m²] of the default hand (the dominant inertia of a geared servo)."""
    return env.joint_armature.tolist()


if __name__ == "__main__":
    sys.exit(main())
