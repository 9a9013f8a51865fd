"""Sim-to-real calibration, as the paper did it, written to one YAML file that simulation and the runtime load.

- **Servo gains**: fit each joint's PD gains so a simulated joint (rotor inertia + PD servo with its torque
  limit) follows measured responses to 1 Hz sinusoidal targets. Input CSV: ``time, joint, commanded,
  measured`` (seconds, joint name, radians). ``tacbpm-train --env.calibration calibration.yaml`` uses them.
- **Tactile**: map raw pad readings to forces and contact points from reference presses. Input CSV:
  ``pad, raw_force, force, raw_x, raw_y, raw_z, x, y, z`` (pad index, raw units, newtons, raw units, metres
  in the pad frame). Per pad a linear force map and an affine point map (least squares); the runtime applies it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml


def simulate_servo(
    commanded: np.ndarray, dt: float, *, kp: float, kd: float, inertia: float, torque_limit: float, q0: float = 0.0
) -> np.ndarray:
    """Joint response of I·q̈ = clip(kp·(u − q) − kd·q̇, ±τmax) to targets ``commanded`` (semi-implicit Euler)."""
    q, qd = q0, 0.0
    out = np.empty_like(commanded, dtype=float)
    for i, u in enumerate(commanded):
        tau = np.clip(kp * (u - q) - kd * qd, -torque_limit, torque_limit)
        qd += dt * tau / inertia
        q += dt * qd
        out[i] = q
    return out


def fit_servo_gains(
    csv_path: str | Path,
    *,
    inertia: dict[str, float],
    torque_limit: dict[str, float],
    initial: tuple[float, float] = (3.0, 0.1),
) -> dict[str, dict[str, float]]:
    """Least-squares kp, kd per joint from measured sinusoid responses.

    Args:
        csv_path: ``time, joint, commanded, measured`` rows (uniform time steps per joint).
        inertia: Effective inertia [kg·m²] per joint (rotor armature plus links), from the hand description.
        torque_limit: Servo torque limit [N·m] per joint.
        initial: Starting (kp, kd).

    Returns:
        ``{joint: {"kp": ..., "kd": ..., "rmse": ...}}`` (rmse in radians).
    """
    from scipy.optimize import least_squares

    rows: dict[str, list[tuple[float, float, float]]] = {}
    with open(csv_path) as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["joint"], []).append((float(r["time"]), float(r["commanded"]), float(r["measured"])))
    out = {}
    for joint, data in rows.items():
        t, u, y = (np.asarray(c) for c in zip(*sorted(data), strict=True))
        dt = float(np.median(np.diff(t)))

        def residual(
            x: np.ndarray, u: np.ndarray = u, y: np.ndarray = y, dt: float = dt, joint: str = joint
        ) -> np.ndarray:
            return (
                simulate_servo(
                    u, dt, kp=x[0], kd=x[1], inertia=inertia[joint], torque_limit=torque_limit[joint], q0=y[0]
                )
                - y
            )

        fit = least_squares(residual, np.asarray(initial, dtype=float), bounds=([1e-3, 1e-5], [1e3, 1e2]))
        out[joint] = {"kp": float(fit.x[0]), "kd": float(fit.x[1]), "rmse": float(np.sqrt(np.mean(fit.fun**2)))}
    return out


def fit_tactile(csv_path: str | Path, num_pads: int = 5) -> dict[int, dict[str, list]]:
    """Per pad: force = gain·raw + offset, point = A·raw_point + b (least squares over the reference presses)."""
    presses: dict[int, list[list[float]]] = {p: [] for p in range(num_pads)}
    with open(csv_path) as f:
        for r in csv.DictReader(f):
            presses[int(r["pad"])].append(
                [float(r[k]) for k in ("raw_force", "force", "raw_x", "raw_y", "raw_z", "x", "y", "z")]
            )
    out = {}
    for pad, rows in presses.items():
        if len(rows) < 4:
            raise ValueError(f"pad {pad} needs at least 4 reference presses, got {len(rows)}")
        a = np.asarray(rows)
        gain, offset = np.polyfit(a[:, 0], a[:, 1], 1)
        design = np.c_[a[:, 2:5], np.ones(len(a))]
        sol, *_ = np.linalg.lstsq(design, a[:, 5:8], rcond=None)
        out[pad] = {
            "force_gain": float(gain),
            "force_offset": float(offset),
            "point_matrix": sol[:3].T.tolist(),
            "point_offset": sol[3].tolist(),
        }
    return out


@dataclass
class Calibration:
    """Servo gains per joint name and tactile maps per pad index."""

    servo: dict[str, dict[str, float]] = field(default_factory=dict)
    tactile_maps: dict[int, dict[str, list]] = field(default_factory=dict)

    def tactile(self, raw_force: np.ndarray, raw_point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw readings -> forces [N] (0 where there is no contact) and points [m] in the pad frames."""
        force = np.asarray(raw_force, dtype=np.float32).copy()
        point = np.asarray(raw_point, dtype=np.float32).copy()
        for pad, m in self.tactile_maps.items():
            touching = force[pad] > 0
            force[pad] = max(0.0, m["force_gain"] * force[pad] + m["force_offset"]) if touching else 0.0
            point[pad] = np.asarray(m["point_matrix"]) @ point[pad] + np.asarray(m["point_offset"])
        return force, point

    def save(self, path: str | Path) -> Path:
        """Write the YAML file (whole or not at all)."""
        from tacbpm.files import atomic_write

        atomic_write(
            path,
            yaml.safe_dump(
                {"servo": self.servo, "tactile": {int(k): v for k, v in self.tactile_maps.items()}}, sort_keys=True
            ),
        )
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration YAML.

        Raises:
            FileNotFoundError: If the file is missing.
            ValueError: If it is not valid YAML (file, line and problem named).
        """
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except yaml.YAMLError as err:
            from tacbpm.files import yaml_problem

            raise ValueError(f"calibration {path}: not valid YAML ({yaml_problem(err)})") from None
        return cls(
            servo=data.get("servo", {}), tactile_maps={int(k): v for k, v in (data.get("tactile") or {}).items()}
        )
