"""Generate the 22-DoF tactile hand MJCF from its facts table.

Reads ``robots/tacbpm_hand/hand_facts.yaml`` and writes ``robots/tacbpm_hand/hand.xml``. The output
depends only on the table, so running this twice gives the same bytes (a test checks it).

    python tools/make_hand.py            # regenerate
    python tools/make_hand.py --check    # exit 1 if hand.xml is out of date
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import yaml
from _generated import write_or_check

ROOT = Path(__file__).resolve().parents[1]
FACTS = ROOT / "robots" / "tacbpm_hand" / "hand_facts.yaml"
OUT = ROOT / "robots" / "tacbpm_hand" / "hand.xml"
KNUCKLE_MASS = 0.004
"""Mass [kg] of the small body between two joints that share a point."""


def fmt(*values: float) -> str:
    """Format numbers compactly and deterministically."""
    return " ".join(f"{v:.6g}" if abs(v) > 1e-12 else "0" for v in values)


def quat_from_yaw_roll(yaw: float, roll: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of Rz(yaw)·Rx(roll)."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(roll / 2), math.sin(roll / 2)
    return (cz * cx, cz * sx, sz * sx, sz * cx)


def friction(facts: dict, *, pad: bool = False) -> str:
    """MJCF friction triple (sliding, torsional, rolling) of a link or a pad, plus the link colour."""
    if pad:
        return fmt(facts["pad_friction"], 0.005, 0.0001)
    return fmt(facts["link_friction"], 0.005, 0.0001) + f'" rgba="{LINK_RGBA}'


LINK_RGBA = "0.22 0.42 0.85 1"
"""Colour of the links and palm (the viewer's browser test looks for it)."""


def capsule_mass(radius: float, length: float, density: float) -> float:
    """Mass [kg] of a capsule with the given radius and segment length."""
    return density * (math.pi * radius**2 * length + 4.0 / 3.0 * math.pi * radius**3)


def joint_xml(joint: list, servo: dict, indent: str) -> str:
    """One hinge joint element."""
    name, axis, cls, lower, upper, _nominal = joint
    s = servo[cls]
    return (
        f'{indent}<joint name="{name}" axis="{fmt(*axis)}" range="{fmt(lower, upper)}" '
        f'armature="{fmt(s["armature"])}" damping="{fmt(s["damping"])}" '
        f'actuatorfrcrange="{fmt(-s["torque"], s["torque"])}"/>\n'
    )


def knuckle_name(joint_name: str) -> str:
    """thumb_cmc_flex -> thumb_cmc_knuckle."""
    return joint_name.rsplit("_", 1)[0] + "_knuckle"


def finger_xml(finger: str, spec: dict, facts: dict, indent: str, base_pos: list[float]) -> tuple[str, list]:
    """Nested bodies of one finger; returns the XML and the joints in kinematic order."""
    servo = facts["servo"]
    r = facts["link_radius"]
    r_pad = facts["pad_radius"]
    density = facts["density"]
    link_names = ["metacarpal", "proximal", "distal"] if finger == "thumb" else ["proximal", "middle", "distal"]
    quat = quat_from_yaw_roll(spec.get("yaw", 0.0), spec.get("roll", 0.0))
    xml = ""
    closers = []
    joints_out = []
    pos = base_pos
    for group, link, length in zip(spec["joints"], link_names, spec["links"], strict=True):
        ind = indent + "  " * len(closers)
        if len(group) == 2:
            # knuckle: first joint of the pair, negligible mass
            xml += f'{ind}<body name="{knuckle_name(group[0][0])}" pos="{fmt(*pos)}"'
            xml += f' quat="{fmt(*quat)}">\n' if quat is not None else ">\n"
            inertia = 0.4 * KNUCKLE_MASS * (0.005**2)
            xml += (
                f'{ind}  <inertial pos="0 0 0" mass="{fmt(KNUCKLE_MASS)}" '
                f'diaginertia="{fmt(inertia, inertia, inertia)}"/>\n'
            )
            xml += joint_xml(group[0], servo, ind + "  ")
            joints_out.append(group[0])
            closers.append(ind + "</body>\n")
            ind = indent + "  " * len(closers)
            pos, quat = [0.0, 0.0, 0.0], None
        name = f"{finger}_{link}"
        xml += f'{ind}<body name="{name}" pos="{fmt(*pos)}"'
        xml += f' quat="{fmt(*quat)}">\n' if quat is not None else ">\n"
        xml += joint_xml(group[-1], servo, ind + "  ")
        joints_out.append(group[-1])
        if link == "distal":
            seg = length - r_pad
            xml += (
                f'{ind}  <geom name="{name}_geom" type="capsule" fromto="0 0 0 {fmt(seg)} 0 0" size="{fmt(r)}" '
                f'mass="{fmt(capsule_mass(r, seg, density))}" friction="{friction(facts)}"/>\n'
            )
            pad_mass = density * 4.0 / 3.0 * math.pi * r_pad**3 * 0.5
            xml += (
                f'{ind}  <geom name="{finger}_pad" type="sphere" pos="{fmt(seg)} 0 0" size="{fmt(r_pad)}" '
                f'mass="{fmt(pad_mass)}" friction="{friction(facts, pad=True)}" rgba="0.9 0.35 0.2 1"/>\n'
            )
        else:
            xml += (
                f'{ind}  <geom name="{name}_geom" type="capsule" fromto="0 0 0 {fmt(length)} 0 0" size="{fmt(r)}" '
                f'mass="{fmt(capsule_mass(r, length, density))}" friction="{friction(facts)}"/>\n'
            )
        closers.append(ind + "</body>\n")
        pos, quat = [length, 0.0, 0.0], None
    for closer in reversed(closers):
        xml += closer
    return xml, joints_out


def make_hand_xml(facts: dict) -> tuple[str, list[list]]:
    """MJCF text of the hand and its joints (kinematic order, which is Newton's DOF order)."""
    palm = facts["palm"]
    hx, hy, hz = palm["half_size"]
    servo = facts["servo"]
    joints: list[list] = []
    body = ""
    ind = "      "
    for finger, spec in facts["fingers"].items():
        if "cmc" in spec:
            cmc = spec["cmc"]
            # the metacarpal body that carries the finger; its capsule lies along the palm edge
            base_rel = [b - c for b, c in zip(spec["base"], cmc["pos"], strict=True)]
            length = math.hypot(base_rel[0], base_rel[1])
            r = facts["link_radius"]
            body += f'{ind}<body name="{finger}_metacarpal" pos="{fmt(*cmc["pos"])}">\n'
            body += joint_xml(
                [cmc["name"], cmc["axis"], cmc["servo"], cmc["lower"], cmc["upper"], cmc["nominal"]], servo, ind + "  "
            )
            joints.append([cmc["name"], cmc["axis"], cmc["servo"], cmc["lower"], cmc["upper"], cmc["nominal"]])
            body += (
                f'{ind}  <geom name="{finger}_metacarpal_geom" type="capsule" '
                f'fromto="0 0 {fmt(-r)} {fmt(base_rel[0], base_rel[1], -r)}" size="{fmt(r)}" '
                f'mass="{fmt(capsule_mass(r, length, facts["density"]))}" friction="{friction(facts)}"/>\n'
            )
            xml, js = finger_xml(finger, spec, facts, ind + "  ", base_rel)
            body += xml + f"{ind}</body>\n"
        else:
            xml, js = finger_xml(finger, spec, facts, ind, spec["base"])
            body += xml
        joints += js
    actuators = ""
    for name, _axis, cls, lower, upper, _nominal in joints:
        s = servo[cls]
        actuators += (
            f'    <position name="{name}_servo" joint="{name}" kp="{fmt(s["kp"])}" kv="{fmt(s["kv"])}" '
            f'ctrlrange="{fmt(lower, upper)}" forcerange="{fmt(-s["torque"], s["torque"])}"/>\n'
        )
    header = (
        "<!-- Generated by tools/make_hand.py from hand_facts.yaml. Do not edit by hand. -->\n"
        f'<mujoco model="{facts["name"]}">\n'
        '  <compiler angle="radian" autolimits="true"/>\n'
        '  <option timestep="0.005" integrator="implicitfast" cone="elliptic"/>\n'
        "  <worldbody>\n"
        '    <body name="palm" pos="0 0 0">\n'
        f'      <geom name="palm_geom" type="box" pos="0 0 {fmt(-hz)}" size="{fmt(hx, hy, hz)}" '
        f'mass="{fmt(palm["mass"])}" friction="{friction(facts)}"/>\n'
    )
    footer = "    </body>\n  </worldbody>\n  <actuator>\n" + actuators + "  </actuator>\n</mujoco>\n"
    return header + body + footer, joints


def main() -> int:
    """Write (or check) hand.xml."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if hand.xml differs from the generator output")
    args = parser.parse_args()
    facts = yaml.safe_load(FACTS.read_text())
    xml, joints = make_hand_xml(facts)
    if len(joints) != 22:
        print(f"expected 22 joints, the facts table gives {len(joints)}", file=sys.stderr)
        return 1
    return write_or_check({OUT: xml}, check=args.check, tool="make_hand.py")


if __name__ == "__main__":
    sys.exit(main())
