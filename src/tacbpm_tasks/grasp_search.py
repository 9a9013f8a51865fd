"""``tacbpm-grasps``: find stable in-hand grasps of an object in a hand and cache them for the resets.

A small sphere put on a palm-up hand rolls off, so episodes start from grasps that are known to
hold. For each batch of worlds this tool

1. places the object at a random pose just above the palm, gravity off, hand at its nominal posture;
2. closes the fingers towards a random closing posture over 1 s, keeping the object still;
3. sets the servo targets a bounded squeeze beyond where the fingers stopped, turns gravity on and
   lets the grasp settle for 1 s, then records hand joints, targets and object pose (palm frame);
4. validates the recorded grasp for 2 s under gravity and small random pushes, keeping it only if
   the object neither drops nor moves more than ``--max-shift``;
5. starts each grasp that passed through the task's own reset (its joint and object noise, its servos, the
   passive joints where their couplings put them) and keeps it only if the object stays 2 s;
6. measures the chosen cache afresh the same way (new noise): that share is the cache's ``hold rate``. A cache
   below ``--min-hold`` (0.9), or with fewer grasps than ``--grasps``, is reported and the command exits 1
   (the first is not written).

The cache goes where the environment looks for it (:func:`tacbpm_tasks.mdp.grasps.grasp_path`): the catalog's
``objects/grasps/`` for the default hand and catalog objects, next to a user's mesh (``<stem>.grasps/``), or next
to a user's hand file (``grasps/<file stem>-<hand key>/``: a hash of the file, the files it names and the
HandSpec, so two hand files in one folder get two caches and an edited hand does not use its old one).

    tacbpm-grasps --objects sphere_0.5,block_03 --grasps 64
    tacbpm-grasps --objects in_hand                                # every in-hand object of the catalog
    tacbpm-grasps --robot my_hand.yaml --objects sphere_0.6,my_mug.obj
"""

from __future__ import annotations

import argparse
import sys
import time

import newton
import numpy as np
import torch

import tacbpm_tasks
from tacbpm_tasks.assets.hand import HandSpec, load_hand_spec
from tacbpm_tasks.mdp.grasps import GraspCache, grasp_path, save_grasps
from tacbpm_tasks.mdp.quat import quat_conj, quat_mul, quat_rotate, random_quat

CLOSE_STEPS = 20
SETTLE_STEPS = 20
HOLD_STEPS = 40


def set_gravity(env: object, on: bool) -> None:
    """Gravity on (-9.81 m/s² along -z) or off in every world."""
    g = np.zeros((env.num_envs, 3), dtype=np.float32)
    if on:
        g[:, 2] = -9.81
    env.scene.model.set_gravity(g)
    env.scene.notify(int(newton.ModelFlags.MODEL_PROPERTIES))


class PinnedGrasps:
    """A stand-in for the env's grasp table that starts world ``i`` from grasp ``i`` of ``record`` (the validation)."""

    def __init__(self, record: dict, object_scale: torch.Tensor) -> None:
        self.record, self.scale = record, object_scale[:, None]

    def sample(self, world_object: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        """Every world's own grasp (``GraspTable.sample``'s shapes; the generator is not drawn from)."""
        r = self.record
        valid = torch.ones(world_object.shape[0], dtype=torch.bool, device=world_object.device)
        return valid, r["joint_q"], r["joint_target"], r["object_pos"] / self.scale, r["object_quat"]


def hold_from_reset(env: object, record: dict) -> torch.Tensor:
    """Which grasps of ``record`` (one per world) hold the object for 2 s started by the env's own reset, (N,)."""
    table, env.grasp_table = env.grasp_table, PinnedGrasps(record, env.object_scale)
    try:
        env.reset_worlds(torch.ones(env.num_envs, dtype=torch.bool, device=env.device))
    finally:
        env.grasp_table = table
    dropped = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
    for _ in range(HOLD_STEPS):
        *_, extras = env.step(env.normalize_joint(env.joint_target))
        dropped |= extras["drop"] | extras["nonfinite"]
    return ~dropped


def run_batch(env: object, args: argparse.Namespace, gen: torch.Generator) -> tuple[dict, torch.Tensor]:
    """One batch of candidates; returns the recorded states and the mask of grasps that held."""
    sc, N, dev = env.scene, env.num_envs, env.device
    J = env.num_actions
    lo, hi, nom = env.lower, env.upper, env.nominal_q
    # candidate object poses just above the palm
    half = 0.5 * env.object_longest_side
    pos = torch.stack(
        (
            torch.empty(N, device=dev).uniform_(-0.01, 0.05, generator=gen),
            torch.empty(N, device=dev).uniform_(-0.02, 0.02, generator=gen),
            half * torch.empty(N, device=dev).uniform_(0.6, 1.0, generator=gen) + 0.005,
        ),
        -1,
    )
    quat = random_quat(N, generator=gen, device=dev)
    # flexion-like joints close most of the way to their upper limit; lateral joints (range symmetric
    # about the nominal posture, e.g. abduction) spread a little either way
    lateral = ((hi - nom) - (nom - lo)).abs() < 0.1 * (hi - lo)
    frac = torch.empty(N, J, device=dev).uniform_(args.close_min, 1.0, generator=gen)
    spread = torch.empty(N, J, device=dev).uniform_(-0.3, 0.3, generator=gen)
    q_close = torch.where(lateral, nom + spread * 0.5 * (hi - lo), nom + frac * (hi - nom))
    q_close = torch.maximum(torch.minimum(q_close, hi), lo)
    q_open = torch.maximum(nom - 0.3 * (nom - lo), lo).expand(N, -1)

    # half the candidates are fingertip pinches: the object sits between the thumb pad and the pads of
    # one to three other fingers as they would be at the closing posture (small objects need these)
    pinch = torch.rand(N, generator=gen, device=dev) < args.pinch_fraction
    if pinch.any():
        env.set_hand_posture(q_close)
        sc.reset_worlds(torch.ones(N, dtype=torch.bool, device=dev))
        env._update_kinematics()
        tips = env.fingertip_pos
        use = torch.rand(N, tips.shape[1] - 1, generator=gen, device=dev) < 0.5
        use[:, 0] |= ~use.any(-1)  # at least the index finger
        fingers = (tips[:, 1:] * use[..., None]).sum(1) / use.sum(-1, keepdim=True)
        pos = torch.where(pinch[:, None], 0.5 * (tips[:, 0] + fingers), pos)

    def place_object() -> None:
        sc.joint_q[:, env.obj_coord : env.obj_coord + 3] = env.palm_pos + quat_rotate(env.palm_quat, pos)
        sc.joint_q[:, env.obj_coord + 3 : env.obj_coord + 7] = quat_mul(env.palm_quat, quat)
        sc.joint_qd[:, env.obj_dof : env.obj_dof + 6] = 0.0

    set_gravity(env, False)
    env.set_hand_posture(q_open)
    sc.joint_qd[:] = 0.0
    place_object()
    sc.reset_worlds(torch.ones(N, dtype=torch.bool, device=dev))
    for k in range(CLOSE_STEPS):
        sc.joint_target_q[:, env.hand_coords] = q_open + (q_close - q_open) * (k + 1) / CLOSE_STEPS
        place_object()
        sc.step()
    q_now = sc.joint_q[:, env.hand_coords]
    target = q_now + (q_close - q_now).clamp(-args.squeeze, args.squeeze)
    sc.joint_target_q[:, env.hand_coords] = target
    set_gravity(env, True)
    for _ in range(SETTLE_STEPS):
        sc.step()
    env._update_kinematics()
    record = {
        "joint_q": env.joint_pos.clone(),
        "joint_target": target.clone(),
        "object_pos": env.object_pos.clone(),
        "object_quat": env.object_quat.clone(),
    }
    ok = ~env._detect_drops() & torch.isfinite(sc.joint_q).all(-1)
    contacts = (sc.tactile_force > 0).sum(-1)
    ok &= contacts >= args.min_contacts
    for _ in range(HOLD_STEPS):
        push = torch.rand(N, generator=gen, device=dev) < args.push_probability
        dv = (torch.rand(N, 3, generator=gen, device=dev) * 2 - 1) * args.push_velocity
        sc.joint_qd[:, env.obj_dof : env.obj_dof + 3] += dv * push[:, None]
        sc.step()
        env._update_kinematics()
        ok &= ~env._detect_drops()
    shift = (env.object_pos - record["object_pos"]).norm(dim=-1)
    ok &= (shift < args.max_shift) & torch.isfinite(shift)
    rot = quat_mul(env.object_quat, quat_conj(record["object_quat"]))
    ok &= torch.isfinite(rot).all(-1)
    set_gravity(env, True)
    ok &= hold_from_reset(env, record)
    return record, ok


def make_for_object(name: str, args: argparse.Namespace, robot: HandSpec | None = None) -> GraspCache:
    """Grasps of object ``name`` in ``robot`` (the default hand if None) that held from the task's reset.

    Its ``hold_rate`` is measured afresh on the chosen grasps (each started ``--recheck`` times, new noise).
    """
    env = tacbpm_tasks.make(
        "InHandAnyPose", object=name, num_envs=args.batch, device=args.device, seed=args.seed, robot=robot
    )
    gen = torch.Generator(device=env.device)
    gen.manual_seed(args.seed)
    kept = {k: [] for k in ("joint_q", "joint_target", "object_pos", "object_quat")}
    held = 0
    for _ in range(args.max_batches):
        record, ok = run_batch(env, args, gen)
        held += int(ok.sum())
        for k, v in record.items():
            kept[k].append(v[ok])
        if held >= args.grasps:
            break
    chosen = {k: torch.cat(v)[: args.grasps] for k, v in kept.items()}
    G = len(chosen["joint_q"])
    holds = attempts = 0
    for start in range(0, G * args.recheck, env.num_envs):  # every chosen grasp started anew, in batches
        pick = torch.arange(start, start + env.num_envs, device=env.device) % max(G, 1)
        if G:
            holds += int(hold_from_reset(env, {k: v[pick] for k, v in chosen.items()}).sum())
            attempts += env.num_envs
    return GraspCache(
        **{k: v.cpu().numpy() for k, v in chosen.items()},
        joint_names=env.hand.joint_names,
        hold_rate=holds / max(attempts, 1),
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-grasps``."""
    parser = argparse.ArgumentParser(prog="tacbpm-grasps", description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="in_hand", help="comma list (catalog names, mesh files), or in_hand")
    parser.add_argument("--robot", default=None, help="YAML of HandSpec fields (default: the 22-DoF tactile hand)")
    parser.add_argument("--grasps", type=int, default=64, help="grasps to keep per object")
    parser.add_argument("--batch", type=int, default=32, help="candidate worlds per batch")
    parser.add_argument("--max-batches", type=int, default=12)
    parser.add_argument("--close-min", type=float, default=0.5, help="least closing fraction of flexion joints")
    parser.add_argument("--pinch-fraction", type=float, default=0.5, help="candidates placed between fingertips")
    parser.add_argument("--squeeze", type=float, default=0.12, help="target beyond the stopped fingers [rad]")
    parser.add_argument("--min-contacts", type=int, default=2, help="pads touching the object at record time")
    parser.add_argument("--max-shift", type=float, default=0.02, help="largest object motion while holding [m]")
    parser.add_argument("--push-probability", type=float, default=0.1)
    parser.add_argument("--push-velocity", type=float, default=0.05, help="[m/s]")
    parser.add_argument("--min-hold", type=float, default=0.9, help="least hold rate from reset of a kept cache")
    parser.add_argument("--recheck", type=int, default=1, help="fresh starts per chosen grasp for its hold rate")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        robot = load_hand_spec(args.robot) if args.robot else None
        names = tacbpm_tasks.list_objects("in_hand") if args.objects == "in_hand" else args.objects.split(",")
        for name in names:
            tacbpm_tasks.get_object(name)  # unknown names and bad meshes before any simulation
    except (ValueError, KeyError, OSError) as err:
        print(f"tacbpm-grasps: error: {err}", file=sys.stderr)
        return 2
    failed = 0
    for name in names:
        t0 = time.time()
        cache = make_for_object(name, args, robot)
        if len(cache) == 0:
            print(f"{name}: no stable grasp found ({args.max_batches * args.batch} candidates)", file=sys.stderr)
            failed += 1
            continue
        if cache.hold_rate < args.min_hold:
            print(
                f"{name}: the {len(cache)} grasps found hold from the task's reset in {cache.hold_rate:.2f} of "
                f"attempts, below --min-hold {args.min_hold}; nothing written (try --max-batches, --squeeze, "
                "--min-contacts, or check the palm frame and pads with tacbpm-play --robot)",
                file=sys.stderr,
            )
            failed += 1
            continue
        path = save_grasps(grasp_path(name, robot), cache)
        print(
            f"{name}: kept {len(cache)} grasps, hold rate from reset {cache.hold_rate:.2f}, "
            f"{time.time() - t0:.0f} s -> {path}"
        )
        if len(cache) < args.grasps:
            print(f"{name}: found {len(cache)} of the {args.grasps} grasps asked for", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
