"""Generate the arm-hand MJCF: a 7-DoF arm from published DH parameters with the tactile hand on its flange.

Reads ``robots/tacbpm_arm_hand/arm_facts.yaml`` and the hand's generated ``robots/tacbpm_hand/hand.xml``
and writes ``robots/tacbpm_arm_hand/arm_hand.xml``: the arm chain (capsule links between joint
origins, position servos) whose flange carries the hand's whole body tree, so the hand is the same
model as in the in-hand tasks. The output depends only on those two files (a test checks it).

    python tools/make_arm_hand.py            # regenerate (after tools/make_hand.py if the hand changed)
    python tools/make_arm_hand.py --check    # exit 1 if arm_hand.xml is out of date
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml
from _generated import write_or_check

ROOT = Path(__file__).resolve().parents[1]
FACTS = ROOT / "robots" / "tacbpm_arm_hand" / "arm_facts.yaml"
HAND = ROOT / "robots" / "tacbpm_hand" / "hand.xml"
HAND_FACTS = ROOT / "robots" / "tacbpm_hand" / "hand_facts.yaml"
OUT = ROOT / "robots" / "tacbpm_arm_hand" / "arm_hand.xml"


def fmt(*values: float) -> str:
    """Format numbers compactly and deterministically."""
    return " ".join(f"{v:.6g}" if abs(v) > 1e-12 else "0" for v in values)


def capsule_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Diagonal inertia [kg·m²] of a solid cylinder of the capsule's radius and length, axis along z."""
    ixx = mass * (3 * radius**2 + max(length, radius) ** 2) / 12.0
    return ixx, ixx, 0.5 * mass * radius**2


def link_segment(a: float, d: float, alpha: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """Child origin and orientation (w, x, y, z) in the parent joint frame: Trans_x(a) Rot_x(alpha) Trans_z(d)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    pos = (a, -sa * d, ca * d)
    quat = (math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0)
    return pos, quat


def build(facts: dict, hand_root: ET.Element, hand_facts: dict) -> str:
    """The arm-hand MJCF text."""
    r = facts["link_radius"]
    joints = facts["joints"]
    model = ET.Element("mujoco", model=facts["name"])
    ET.SubElement(model, "compiler", angle="radian", autolimits="true")
    ET.SubElement(model, "option", timestep="0.005", integrator="implicitfast", cone="elliptic")
    world = ET.SubElement(model, "worldbody")
    base = ET.SubElement(world, "body", name="arm_base", pos="0 0 0")
    b = facts["base"]
    ET.SubElement(
        base,
        "geom",
        name="arm_base_geom",
        type="cylinder",
        pos=fmt(0, 0, 0.5 * b["height"]),
        size=fmt(b["radius"], 0.5 * b["height"]),
        mass="4",
        rgba=facts["link_rgba"],
    )
    # the column up to joint 2 is symmetric about joint 1's axis, so it can live on the fixed base
    ET.SubElement(
        base,
        "geom",
        name="arm_column_geom",
        type="capsule",
        fromto=fmt(0, 0, b["height"], 0, 0, joints[0][2]),
        size=fmt(facts["link_radius"]),
        mass="0",
        rgba=facts["link_rgba"],
    )
    parent = base
    # joint i's frame relative to its parent's frame (a, alpha of the row, and d), then its link.
    for i, (name, a, d, alpha, lower, upper, torque, mass) in enumerate(joints):
        pos, quat = link_segment(a, d, math.radians(alpha))
        body = ET.SubElement(parent, "body", name=f"arm_link{i + 1}", pos=fmt(*pos), quat=fmt(*quat))
        # the link spans from this joint to the next joint's origin (or the flange)
        if i + 1 < len(joints):
            na, nd, nalpha = joints[i + 1][1], joints[i + 1][2], joints[i + 1][3]
            end, _ = link_segment(na, nd, math.radians(nalpha))
        else:
            end = (0.0, 0.0, facts["flange_d"])
        length = math.dist((0, 0, 0), end)
        mid = tuple(0.5 * e for e in end)
        ixx, iyy, izz = capsule_inertia(mass, r, length)
        ET.SubElement(body, "inertial", pos=fmt(*mid), mass=fmt(mass), diaginertia=fmt(ixx, iyy, izz))
        s = facts["servo"]["big" if i < 4 else "small"]
        ET.SubElement(
            body,
            "joint",
            name=name,
            axis="0 0 1",
            range=fmt(lower, upper),
            armature=fmt(s["armature"]),
            damping=fmt(s["damping"]),
            actuatorfrcrange=fmt(-torque, torque),
        )
        if length > 1e-6:
            ET.SubElement(
                body,
                "geom",
                name=f"arm_link{i + 1}_geom",
                type="capsule",
                fromto=fmt(0, 0, 0, *end),
                size=fmt(0.8 * r if i >= 4 else r),
                mass="0",
                rgba=facts["link_rgba"],
            )
        parent = body
    flange = ET.SubElement(parent, "body", name="flange", pos=fmt(0, 0, facts["flange_d"]))
    ET.SubElement(flange, "inertial", pos="0 0 0", mass="0.01", diaginertia="1e-06 1e-06 1e-06")
    m = facts["hand_mount"]
    L = m["adapter_length"]
    ET.SubElement(
        flange,
        "geom",
        name="wrist_adapter_geom",
        type="cylinder",
        pos=fmt(0, 0, 0.5 * L),
        size=fmt(m["adapter_radius"], 0.5 * L),
        mass="0.2",
        rgba=facts["link_rgba"],
    )
    # palm origin such that the palm's proximal edge (wrist point) sits on the adapter's end
    hx, _, hz = hand_facts["palm"]["half_size"]
    w = (-hx, 0.0, -hz)  # wrist point in the palm frame (the palm box spans z in [-2 hz, 0])
    qw, qx, qy, qz = m["quat"]
    rot = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    rw = [sum(rot[k][j] * w[j] for j in range(3)) for k in range(3)]
    palm_pos = (-rw[0], -rw[1], L - rw[2])
    palm = hand_root.find("worldbody/body")
    if palm is None:
        raise ValueError(f"{HAND} has no body under <worldbody>")
    palm.set("pos", fmt(*palm_pos))
    palm.set("quat", fmt(qw, qx, qy, qz))
    flange.append(palm)
    actuators = ET.SubElement(model, "actuator")
    hand_actuators = hand_root.find("actuator")
    for hand_act in hand_actuators if hand_actuators is not None else ():
        actuators.append(hand_act)
    for i, (name, _a, _d, _alpha, lower, upper, torque, _mass) in enumerate(joints):
        s = facts["servo"]["big" if i < 4 else "small"]
        ET.SubElement(
            actuators,
            "position",
            name=f"{name}_servo",
            joint=name,
            kp=fmt(s["kp"]),
            kv=fmt(s["kv"]),
            ctrlrange=fmt(lower, upper),
            forcerange=fmt(-torque, torque),
        )
    ET.indent(model, space="  ")
    header = "<!-- Generated by tools/make_arm_hand.py from arm_facts.yaml and hand.xml. Do not edit by hand. -->\n"
    return header + ET.tostring(model, encoding="unicode") + "\n"


def generate() -> str:
    """The arm-hand MJCF text from the committed inputs."""
    facts = yaml.safe_load(FACTS.read_text())
    hand_root = ET.fromstring(HAND.read_text())
    return build(facts, hand_root, yaml.safe_load(HAND_FACTS.read_text()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if arm_hand.xml is out of date")
    args = parser.parse_args()
    return write_or_check({OUT: generate()}, check=args.check, tool="make_arm_hand.py")


if __name__ == "__main__":
    sys.exit(main())
