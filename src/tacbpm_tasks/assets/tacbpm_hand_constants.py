"""Name lists of the 22-DoF tactile hand (``robots/tacbpm_hand/hand.xml``).

Every observation and action size of the default hand derives from these lists. They are checked
against the generated MJCF by ``tests/tacbpm_tasks/test_assets.py``.
"""

from __future__ import annotations

MJCF_PATH = "robots/tacbpm_hand/hand.xml"
"""Hand description, relative to the asset root."""

PALM_BODY = "palm"
"""Root body of the hand (fixed to the world, palm facing +z)."""

JOINT_NAMES: tuple[str, ...] = (
    "thumb_cmc_flex",
    "thumb_cmc_abd",
    "thumb_mcp_flex",
    "thumb_mcp_abd",
    "thumb_ip",
    "index_mcp_abd",
    "index_mcp_flex",
    "index_pip",
    "index_dip",
    "middle_mcp_abd",
    "middle_mcp_flex",
    "middle_pip",
    "middle_dip",
    "ring_mcp_abd",
    "ring_mcp_flex",
    "ring_pip",
    "ring_dip",
    "little_cmc",
    "little_mcp_abd",
    "little_mcp_flex",
    "little_pip",
    "little_dip",
)
"""Actuated joints in action order (thumb 5, index/middle/ring 4, little 5)."""

FINGERTIP_BODIES: tuple[str, ...] = ("thumb_distal", "index_distal", "middle_distal", "ring_distal", "little_distal")
"""Fingertip bodies carrying the tactile pads, thumb first."""

PAD_SHAPES: tuple[str, ...] = ("thumb_pad", "index_pad", "middle_pad", "ring_pad", "little_pad")
"""Tactile pad shapes, one per fingertip body; contact positions are reported in their frames."""

NOMINAL_Q: tuple[float, ...] = (
    0.35,
    0.70,
    0.30,
    0.00,
    0.30,
    0.00,
    0.35,
    0.35,
    0.25,
    0.00,
    0.35,
    0.35,
    0.25,
    0.00,
    0.35,
    0.35,
    0.25,
    0.10,
    0.00,
    0.35,
    0.35,
    0.25,
)
"""Nominal (relaxed) posture [rad], the reference of the posture penalty."""
