"""Throughput of the InHandAnyPose environment next to the bare physics of the same scene.

For each world count it builds the environment once and measures, in the same process, while the
environment runs on random actions (so the physics sees the same contacts, drops and resets in every
measurement — the solver's cost depends on them: a hand resting on a settled object converges in fewer
iterations than one thrashing under random targets):

- ``physics``: the substeps alone (collision + MuJoCo-Warp steps, replayed as their own graph) in place
  of the env's step graph on every other env step, timed around the replay: the ceiling;
- ``sim``: the env's step graph (physics + contact sensor + tactile kernel) on the steps in between,
  timed around the replay;
- ``env``: ``env.step(random actions)`` — actions, graph, observations, rewards, resets;
- ``train``: PPO teacher training (rollout + update, the default agent settings), with ``--train-iterations``,
  and the seconds per PPO update; with ``--teachers 8192`` (world counts) the same for the eight sphere
  teachers in one simulation of as many worlds (one batched network), and their ratios to the single teacher;
  the eight-sphere scene's own env rate and one PPO over it (``teachers_scene_*``) split the ratio into the
  scene's physics and the batched learner (``teachers_over_single_same_scene``); ``--compile default`` adds
  the single teacher trained with rsl_rl's ``torch.compile`` of its networks (``compiled_*``); the single
  teacher also trained by our batched PPO with one teacher (``batched_single_*``: the same update as rsl_rl's,
  tested, without its per-minibatch host reads), the same with TF32 tensor-core matmuls
  (``batched_single_tf32_*``, ``torch.set_float32_matmul_precision("high")``), and on CUDA the host
  synchronizations one training iteration of each makes (``*_host_syncs_per_iteration``), so the train/env gap
  splits into the learner's arithmetic and its waits on the device;

in control steps per second summed over worlds (env-steps/s), plus the time to the first step
(build, kernel compile/load, graph capture), the device memory the environment took, the largest
constraint-row and contact counts the solver met (to size ``sim.njmax``/``sim.nconmax``), the
worlds reset for non-finite physics during the run, and the torch ops per ``env.step`` that are not views
(``torch_ops_per_env_step``: the kernels the torch part of a step launches on a GPU).

``--variants`` repeats every row with other physics settings (``SimCfg`` fields), named, e.g.
``--variants "base:;iters10:solver_iterations=10,ls_iterations=10;noground:ground_plane=false"``: the
numbers of one run on one card are then comparable (a setting is kept only if the hold test, the
non-finite count and a teacher A/B agree, see docs/benchmarks.md).

``--taxels`` repeats every row with the fingertip taxel grids on (``tactile.taxels``, the default 10 × 7 grid per
pad; variant ``<name>+taxels``): the cost of the grids in the same run, with the memory their buffers take
(``taxel_buffers_mib_per_1k_worlds``, any device; on CUDA ``device_mem_mib_per_1k_worlds`` has the whole env's).

With ``--profile K`` the torch profiler records K more ``env.step`` calls per world count and writes
the ops table (host and device time, sorted by host time) to ``profile_<device>_<worlds>.txt`` next to
``--out``; on CUDA the row also counts the host-device synchronizations one ``env.step`` makes
(``torch.cuda.set_sync_debug_mode``), the syncs that keep the host from queueing ahead.

    python tools/bench_env.py --device cpu --worlds 4,16 --steps 50
    python tools/bench_env.py --device cuda:0 --worlds 1024,4096,8192 --profile 20 --out results/bench.json
    python tools/bench_env.py --device cuda:0 --worlds 8192 --variants "base:;iters10:solver_iterations=10"
    python tools/bench_env.py --device cpu --worlds 1024,8192 --steps 5 --taxels --out results/bench_taxels_cpu.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from pathlib import Path

import torch
import warp as wp

import tacbpm_tasks


def sync(device: str) -> None:
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn: object, steps: int, device: str) -> float:
    """Seconds per call of ``fn`` over ``steps`` calls (after one warm-up call)."""
    fn()
    sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    sync(device)
    return (time.perf_counter() - t0) / steps


def scene_step_times(env: object, variants: list, env_step: object, steps: int, device: str) -> list[float]:
    """Seconds per call of each of ``variants`` standing in for the env's scene step, timed alone.

    The variants take turns, one per env step (``steps`` env steps each), so all of them see the same
    states; the rest of each env step runs as usual.
    """
    totals = [0.0] * len(variants)
    turn = [0]

    def timed_scene_step() -> None:
        i = turn[0] % len(variants)
        sync(device)
        t0 = time.perf_counter()
        variants[i]()
        sync(device)
        totals[i] += time.perf_counter() - t0
        turn[0] += 1

    env.scene.step = timed_scene_step  # shadows the method for these steps only
    try:
        for _ in range(len(variants)):  # warm-up
            env_step()
        totals[:] = [0.0] * len(variants)
        for _ in range(steps * len(variants)):
            env_step()
    finally:
        del env.scene.step
    return [t / steps for t in totals]


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return f"CPU ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def parse_variants(spec: str) -> list[tuple[str, dict]]:
    """``name:key=value,key=value;name2:...`` -> [(name, {SimCfg field: value})] (values parsed as YAML)."""
    from tacbpm.config_io import parse_yaml

    out = []
    for item in (v.strip() for v in spec.split(";") if v.strip()):
        name, _, body = item.partition(":")
        pairs = [kv.split("=", 1) for kv in body.split(",") if kv.strip()]
        out.append((name, {k.strip(): parse_yaml(v) for k, v in pairs}))
    return out or [("base", {})]


def make_env(
    args: argparse.Namespace, worlds: int, sim: dict, objects: tuple[str, ...] | None = None, taxels: bool = False
) -> object:
    objects = objects or (args.object,)
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=objects, num_envs=worlds, device=args.device)
    cfg.curriculum.per_object = len(objects) > 1
    cfg.tactile.taxels = tacbpm_tasks.TaxelCfg() if taxels else None
    for key, value in sim.items():
        if not hasattr(cfg.sim, key):
            raise SystemExit(f"--variants: SimCfg has no field '{key}'")
        setattr(cfg.sim, key, value)
    return tacbpm_tasks.make_from_cfg(cfg)


HOLD_OBJECTS = ("sphere_0.3", "sphere_0.5", "sphere_1.0")


def hold_check(args: argparse.Namespace, worlds: int, sim: dict, steps: int = 40) -> dict:
    """The grasp-cache hold test under physics settings ``sim``.

    Returns the fraction of cached grasps (three sphere scales, evaluation setting) still in hand after ``steps``
    control steps (2 s) of held targets, and the world-steps whose constraint rows overflowed ``njmax``.
    """
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=HOLD_OBJECTS, num_envs=worlds, device=args.device)
    for key, value in sim.items():
        setattr(cfg.sim, key, value)
    env = tacbpm_tasks.make_from_cfg(tacbpm_tasks.evaluation_setting(cfg))
    dropped = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
    env.pop_episode_log()
    for _ in range(steps):
        _, _, _, extras = env.step(env.normalize_joint(env.joint_target))
        dropped |= extras["drop"] | extras["nonfinite"]
    log = env.pop_episode_log()[0]
    held = {o: float(1.0 - dropped[env.world_object == k].float().mean()) for k, o in enumerate(HOLD_OBJECTS)}
    return {"hold_fraction": held, "hold_overflow": log.get("Physics/constraint_overflow", 0.0)}


def random_steps(env: object, actions: list[torch.Tensor]) -> object:
    """A function that steps ``env`` with the next of ``actions`` (cycling) on each call."""
    k = [0]

    def step() -> None:
        env.step(actions[k[0] % len(actions)])
        k[0] += 1

    return step


def bench_one(
    args: argparse.Namespace,
    worlds: int,
    variant: str = "base",
    sim: dict | None = None,
    *,
    first: bool = True,
    taxels: bool = False,
) -> dict:
    """One row: ``worlds`` worlds, physics settings ``sim``, taxels on or off; profile and training if ``first``."""
    cuda = args.device.startswith("cuda")
    free_before = torch.cuda.mem_get_info(torch.device(args.device))[0] if cuda else 0
    t0 = time.perf_counter()
    env = make_env(args, worlds, sim or {}, taxels=taxels)
    env.step(torch.zeros(worlds, env.num_actions, device=env.device))
    sync(args.device)
    first_step_s = time.perf_counter() - t0
    mem = 0
    if cuda:
        mem = free_before - torch.cuda.mem_get_info(torch.device(args.device))[0]
    sc = env.scene
    physics_graph = sc.record(sc.simulate_physics) if sc.graph is not None else None

    def physics() -> None:
        if physics_graph is not None:
            wp.capture_launch(physics_graph)
        else:
            sc.simulate_physics()

    gen = torch.Generator(device=env.device)
    gen.manual_seed(0)
    actions = [torch.rand(worlds, env.num_actions, generator=gen, device=env.device) * 2 - 1 for _ in range(8)]
    env_step = random_steps(env, actions)

    t_phys, t_sim = scene_step_times(env, [physics, sc.step], env_step, args.steps, args.device)
    t_env = timed(env_step, args.steps, args.device)
    peak_rows, peak_contacts = solver_peaks(env, env_step, args.steps)
    # before training: the rollout leaves the env's buffers as inference tensors
    syncs, sync_sites = count_syncs(env_step) if cuda else (None, [])
    torch_ops = count_torch_ops(env_step)
    if args.profile > 0 and first:
        profile_env(env_step, args, worlds)
    train_rate = update_s = teachers_rate = teachers_update_s = scene_env_rate = scene_rate = scene_update_s = None
    compiled_rate = compiled_update_s = batched_rate = batched_update_s = train_syncs = batched_syncs = None
    tf32_rate = tf32_update_s = None
    if args.train_iterations > 0 and first:
        from tacbpm.config import AgentCfg, ppo_train_dict
        from tacbpm.runners import PpoRunner
        from tacbpm.runners.multi_teacher_runner import MultiTeacherRunner

        runner = PpoRunner(env, ppo_train_dict(AgentCfg(), env), log_dir=None, device=env.device, progress=False)
        train_rate, update_s = time_training(runner, args)
        train_syncs = count_training_syncs(runner) if cuda else None
        runner = MultiTeacherRunner(env, AgentCfg(), log_dir=None, device=args.device, progress=False)
        batched_rate, batched_update_s = time_training(runner, args)
        batched_syncs = count_training_syncs(runner) if cuda else None
        precision = torch.get_float32_matmul_precision()
        torch.set_float32_matmul_precision("high")  # TF32 tensor cores for float32 matmuls (CUDA)
        try:
            runner = MultiTeacherRunner(env, AgentCfg(), log_dir=None, device=args.device, progress=False)
            tf32_rate, tf32_update_s = time_training(runner, args)
        finally:
            torch.set_float32_matmul_precision(precision)
        if args.compile:  # the same with rsl_rl's torch.compile of actor and critic (compiled in the warm-up)
            cfg = ppo_train_dict(AgentCfg(torch_compile_mode=args.compile), env)
            runner = PpoRunner(env, cfg, log_dir=None, device=env.device, progress=False)
            compiled_rate, compiled_update_s = time_training(runner, args)
        if str(worlds) in args.teachers.split(","):
            teachers_env = make_env(args, worlds, sim or {}, objects=tacbpm_tasks.SPHERE_TEACHER_OBJECTS)
            # the eight-sphere scene's own cost: its env step, and one PPO over all of its worlds, so the
            # teachers' ratio to the single teacher splits into physics and learner
            scene_step = random_steps(teachers_env, actions)
            scene_env_rate = worlds / timed(scene_step, args.steps, args.device)
            cfg = ppo_train_dict(AgentCfg(), teachers_env)
            runner = PpoRunner(teachers_env, cfg, log_dir=None, device=teachers_env.device, progress=False)
            scene_rate, scene_update_s = time_training(runner, args)
            runner = MultiTeacherRunner(teachers_env, AgentCfg(), log_dir=None, device=args.device, progress=False)
            teachers_rate, teachers_update_s = time_training(runner, args)
    buffers = (sc.taxel_raw, sc.taxel_out, getattr(sc, "taxel_frame", None))  # the frames exist with taxels only
    taxel_bytes = sum(a.capacity for a in buffers if a is not None)
    row = {
        "worlds": worlds,
        "variant": variant,
        "taxels": taxels,
        "taxel_buffers_mib_per_1k_worlds": taxel_bytes / 2**20 / worlds * 1000 if taxels else None,
        "sim": sim or {},
        "substeps": env.cfg.sim.substeps,
        "physics_steps_per_s": worlds / t_phys,
        "sim_steps_per_s": worlds / t_sim,
        "env_steps_per_s": worlds / t_env,
        "env_over_physics": t_phys / t_env,
        "train_steps_per_s": train_rate,
        "train_over_env": train_rate * t_env / worlds if train_rate else None,
        "update_s": update_s,
        "compiled_train_steps_per_s": compiled_rate,
        "compiled_update_s": compiled_update_s,
        "train_host_syncs_per_iteration": train_syncs,
        "batched_single_train_steps_per_s": batched_rate,
        "batched_single_train_over_env": batched_rate * t_env / worlds if batched_rate else None,
        "batched_single_update_s": batched_update_s,
        "batched_single_host_syncs_per_iteration": batched_syncs,
        "batched_single_tf32_train_steps_per_s": tf32_rate,
        "batched_single_tf32_update_s": tf32_update_s,
        "teachers_train_steps_per_s": teachers_rate,
        "teachers_over_single": teachers_rate / train_rate if teachers_rate else None,
        "teachers_update_s": teachers_update_s,
        "teachers_update_over_single": teachers_update_s / update_s if teachers_update_s else None,
        "teachers_scene_env_steps_per_s": scene_env_rate,
        "teachers_scene_single_ppo_train_steps_per_s": scene_rate,
        "teachers_scene_single_ppo_update_s": scene_update_s,
        "teachers_over_single_same_scene": teachers_rate / scene_rate if teachers_rate else None,
        "teachers_update_over_single_same_scene": teachers_update_s / scene_update_s if teachers_update_s else None,
        "first_step_s": first_step_s,
        "device_mem_mib_per_1k_worlds": mem / 2**20 / worlds * 1000 if mem else None,
        "host_syncs_per_env_step": syncs,
        "host_sync_sites": sync_sites,
        "torch_ops_per_env_step": torch_ops,
        "nonfinite_resets": env.nonfinite_resets,
        "peak_constraint_rows": peak_rows,
        "njmax": int(sc.solver.mjw_data.njmax),
        "peak_contacts": peak_contacts,
        "naconmax": int(sc.solver.mjw_data.naconmax),
    }
    return row


def time_training(runner: object, args: argparse.Namespace) -> tuple[float, float]:
    """(training env-steps/s over ``args.train_iterations`` iterations after a warm-up one, seconds per update)."""
    updates, update = [], runner.alg.update

    def timed_update() -> object:
        sync(args.device)
        t0 = time.perf_counter()
        out = update()
        sync(args.device)
        updates.append(time.perf_counter() - t0)
        return out

    runner.alg.update = timed_update  # shadows the algorithm's method for this measurement
    try:
        runner.learn(1)  # warm-up iteration (allocations, kernels)
        sync(args.device)
        updates.clear()
        t0 = time.perf_counter()
        runner.learn(1 + args.train_iterations)
        sync(args.device)
        elapsed = time.perf_counter() - t0
    finally:
        del runner.alg.update
    steps = args.train_iterations * runner.num_steps * runner.env.num_envs
    return steps / elapsed, sum(updates) / len(updates)


def solver_peaks(env: object, env_step: object, steps: int) -> tuple[int, int]:
    """Largest constraint rows of any world and largest contact count over ``steps`` more env steps (untimed)."""
    mjd = env.scene.solver.mjw_data
    nefc, nacon = wp.to_torch(mjd.nefc), wp.to_torch(mjd.nacon)
    rows = torch.zeros((), dtype=nefc.dtype, device=nefc.device)
    contacts = torch.zeros((), dtype=nacon.dtype, device=nacon.device)
    for _ in range(steps):
        env_step()
        rows = torch.maximum(rows, nefc.max())
        contacts = torch.maximum(contacts, nacon.max())
    return int(rows), int(contacts)


def count_syncs(fn: object, steps: int = 10) -> tuple[float, list[str]]:
    """Mean number of synchronizing torch calls per call of ``fn`` (CUDA only), and where each was made."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        torch.cuda.set_sync_debug_mode("warn")
        try:
            for _ in range(steps):
                fn()
        finally:
            torch.cuda.set_sync_debug_mode("default")
    found = [w for w in caught if "synchroniz" in str(w.message)]
    return len(found) / steps, [f"{w.filename}:{w.lineno}: {str(w.message)[:160]}" for w in found]


def count_training_syncs(runner: object) -> float:
    """Host synchronizations one training iteration (rollout and update) of ``runner`` makes (CUDA only)."""
    syncs, _ = count_syncs(lambda: runner.learn(runner.current_learning_iteration + 1), steps=1)
    return syncs


def count_torch_ops(fn: object, steps: int = 5) -> float:
    """Mean number of torch ops per call of ``fn`` that are not views (on a GPU, each is a kernel launch)."""
    from torch.utils._python_dispatch import TorchDispatchMode

    class Count(TorchDispatchMode):
        ops = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # noqa: ANN001, ANN204
            if not func.is_view:
                Count.ops += 1
            return func(*args, **(kwargs or {}))

    with Count():
        for _ in range(steps):
            fn()
    return Count.ops / steps


def profile_env(fn: object, args: argparse.Namespace, worlds: int) -> Path:
    """Record ``args.profile`` calls of ``fn`` with the torch profiler and write the ops table."""
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if args.device.startswith("cuda") else [])
    sync(args.device)
    with profile(activities=activities) as prof:
        for _ in range(args.profile):
            fn()
        sync(args.device)
    out_dir = Path(args.out).parent if args.out else Path(".")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"profile_{args.device.replace(':', '')}_{worlds}.txt"
    table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=40)
    path.write_text(f"env.step x {args.profile}, {worlds} worlds, {device_name(args.device)}\n{table}\n")
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--worlds", default="4,16", help="comma-separated world counts")
    parser.add_argument("--steps", type=int, default=50, help="timed control steps per measurement")
    parser.add_argument("--object", default="sphere_0.5")
    parser.add_argument("--train-iterations", type=int, default=0, help="also time PPO training (0: skip)")
    parser.add_argument("--profile", type=int, default=0, help="profile this many env steps per world count (0: skip)")
    parser.add_argument("--out", default=None, help="write the rows as JSON here")
    parser.add_argument("--variants", default="", help="physics settings to compare: name:key=value,...;name2:...")
    parser.add_argument("--teachers", default="", help="world counts at which to also time the eight sphere teachers")
    parser.add_argument(
        "--compile", default=None, help="also time PPO training with this agent.torch_compile_mode (e.g. default)"
    )
    parser.add_argument("--hold", type=int, default=0, help="also run the grasp-cache hold test per variant, N worlds")
    parser.add_argument("--taxels", action="store_true", help="also every row with the taxel grids on")
    args = parser.parse_args()
    card = device_name(args.device)
    rows = []
    variants = parse_variants(args.variants)
    for w in args.worlds.split(","):
        for k, (name, sim) in enumerate(variants):
            for taxels in (False, True) if args.taxels else (False,):
                label = f"{name}+taxels" if taxels else name
                rows.append(bench_one(args, int(w), label, sim, first=k == 0 and not taxels, taxels=taxels))
                if args.hold:
                    rows[-1].update(hold_check(args, args.hold, sim))
                print(json.dumps(rows[-1]), flush=True)
            if args.out:  # after every row: a job stopped by its time limit keeps the rows it finished
                Path(args.out).parent.mkdir(parents=True, exist_ok=True)
                report = {"device": card, "object": args.object, "rows": rows}
                Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"InHandAnyPose ({args.object}) on {card}; env-steps/s = control steps (20 Hz) × worlds per second")
    header = [
        "variant",
        "worlds",
        "physics/s",
        "sim/s",
        "env/s",
        "env/phys",
        "train/s",
        "train/env",
        "batched/env",
        "1st step s",
        "MiB/1k",
        "syncs/step",
    ]
    print(" ".join(f"{h:>11}" for h in header))
    for r in rows:
        cells = [
            r["worlds"],
            r["physics_steps_per_s"],
            r["sim_steps_per_s"],
            r["env_steps_per_s"],
            r["env_over_physics"],
            r["train_steps_per_s"],
            r["train_over_env"],
            r["batched_single_train_over_env"],
            r["first_step_s"],
            r["device_mem_mib_per_1k_worlds"],
            r["host_syncs_per_env_step"],
        ]
        text = [f"{r['variant']:>11}", f"{cells[0]:>11d}"] + [
            f"{'-':>11}" if c is None else f"{c:>11.0f}" if c >= 10 else f"{c:>11.2f}" for c in cells[1:]
        ]
        print(" ".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
