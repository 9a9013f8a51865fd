"""The explicit list of task registrations (no automatic discovery)."""

from __future__ import annotations

from tacbpm_tasks.envs.axis_rotation import AxisRotationEnv, make_axis_env_cfg
from tacbpm_tasks.envs.grasp_any_pose import GRASP_TEACHER_OBJECTS, GraspAnyPoseEnv, make_grasp_env_cfg
from tacbpm_tasks.envs.in_hand_any_pose import InHandAnyPoseEnv, make_in_hand_env_cfg
from tacbpm_tasks.registry import TaskEntry, register_task

register_task(
    "InHandAnyPose",
    TaskEntry(
        env_class=InHandAnyPoseEnv,
        cfg_factory=make_in_hand_env_cfg,
        default_objects=("sphere_0.5",),
        description="In-Hand-to-AnyPose: reorient the held object to a goal orientation (success < 0.2 rad)",
    ),
)

register_task(
    "AxisRotation",
    TaskEntry(
        env_class=AxisRotationEnv,
        cfg_factory=make_axis_env_cfg,
        default_objects=("block_03",),
        description="Axis-Conditioned Rotation: rotate the object about one of six signed palm-frame axes",
    ),
)

register_task(
    "GraspAnyPose",
    TaskEntry(
        env_class=GraspAnyPoseEnv,
        cfg_factory=make_grasp_env_cfg,
        default_objects=GRASP_TEACHER_OBJECTS,
        description="Grasp-to-AnyPose: an arm-hand grasps a tool from the table and brings it to goal poses (29-D)",
        object_families=("tool", "mesh"),
    ),
)
