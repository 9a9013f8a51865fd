"""Name lists of the arm-hand embodiment (``robots/tacbpm_arm_hand/arm_hand.xml``).

A 7-DoF arm (Panda kinematics, ``tools/make_arm_hand.py``) with the 22-DoF tactile hand on its flange.

The action is ``[hand (22), arm (7)]`` (the paper's 29-D arm-hand action). Every size derives from
these lists; ``tests/tacbpm_tasks/test_assets.py`` checks them against the generated MJCF.
"""

from __future__ import annotations

from tacbpm_tasks.assets import tacbpm_hand_constants as hand

MJCF_PATH = "robots/tacbpm_arm_hand/arm_hand.xml"
"""Arm-hand description, relative to the asset root."""

ARM_JOINT_NAMES: tuple[str, ...] = tuple(f"arm_joint{i}" for i in range(1, 8))
"""The arm's joints, base to flange."""

JOINT_NAMES: tuple[str, ...] = hand.JOINT_NAMES + ARM_JOINT_NAMES
"""Actuated joints in action order: the hand's 22, then the arm's 7."""

ARM_HOME_Q: tuple[float, ...] = (0.0, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785)
"""Arm posture [rad] at episode start: palm about 0.3 m above the table at x = 0.58 m, fingers down."""

NOMINAL_Q: tuple[float, ...] = hand.NOMINAL_Q + ARM_HOME_Q
"""Nominal posture [rad] per joint (the hand relaxed, the arm at home)."""

TABLE_CONTACT_BODIES: tuple[str, ...] = ("arm_link3", "arm_link4", "arm_link5", "arm_link6", "arm_link7", "palm")
"""Bodies whose contact with the table is penalized (the fingers may touch it to pick things up)."""
