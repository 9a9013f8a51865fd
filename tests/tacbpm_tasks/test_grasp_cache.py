"""Episodes that start from the committed grasp cache keep the object in hand while the targets are held."""

import torch

import tacbpm_tasks
from tacbpm_tasks.mdp.grasps import load_grasps

OBJECTS = ("sphere_0.3", "sphere_0.5", "sphere_1.0")
HOLD_STEPS = 40  # 2 s at 20 Hz


def test_every_in_hand_object_has_a_cache_for_the_default_hand():
    hand = tacbpm_tasks.default_hand()
    for name in tacbpm_tasks.list_objects("in_hand"):
        cache = load_grasps(name, hand)
        assert cache is not None and len(cache) >= 16, name
        assert cache.joint_q.shape == (len(cache), 22) and cache.object_quat.shape == (len(cache), 4)


def test_cached_grasps_hold_for_two_seconds(capsys):
    env = tacbpm_tasks.make("InHandAnyPose", object=",".join(OBJECTS), num_envs=24, seed=5, play=True)
    dropped = torch.zeros(env.num_envs, dtype=torch.bool)
    for _ in range(HOLD_STEPS):
        _, _, done, extras = env.step(env.normalize_joint(env.joint_target))
        dropped |= extras["drop"] | extras["nonfinite"]
        assert not (done.bool() & ~dropped & ~extras["success"]).any()  # nothing else ends an episode in 2 s
    fractions = {}
    for k, name in enumerate(OBJECTS):
        worlds = env.world_object == k
        fractions[name] = 1.0 - dropped[worlds].float().mean().item()
    with capsys.disabled():
        print("\nfraction of cached grasps held for 2 s:", {k: round(v, 2) for k, v in fractions.items()})
    for name, held in fractions.items():
        assert held >= 0.75, f"{name}: only {held:.0%} of cached grasps held for 2 s"
