"""``tacbpm-play``: watch a policy in the browser, record rollouts to MCAP, replay them.

    tacbpm-play --task InHandAnyPose --object block_03 --checkpoint runs/.../model.pt   # http://localhost:8080
    tacbpm-play --object sphere_0.5 --policy zero --record rollout.mcap --steps 200 --headless
    tacbpm-play --replay rollout.mcap
    tacbpm-play --checkpoint model.pt --video rollout.mp4 --steps 200 --headless --no-realtime   # offscreen video
    tacbpm-play --replay rollout.mcap --video rollout.gif --video-worlds 0,1
    tacbpm-play --object sphere_1.0 --policy hold --taxels --video grids.mp4 --video-hand-alpha 0.4 --headless
    tacbpm-play --robot robots/leap16_hand/hand.yaml --object sphere_0.6 --policy hold   # your hand, before training

The policy runs deterministically; episode outcomes are printed as they happen. Without a checkpoint
the policy holds the grasp's servo targets, or gives zero or random actions. ``--record`` writes joint
coordinates, targets, object pose, goal and tactile readings of every world at every control step (see
``tacbpm.logging.rollout``), which Foxglove and ``--replay`` read. With taxel grids on (a taxel policy's
environment, or ``--taxels``) the viewer's image panel, the video and the recording also show them: heat maps
of pressure with each pad's shear arrow, and ``foxglove.RawImage`` topics of the first worlds' grids.
"""

from __future__ import annotations

import sys
import time
import webbrowser
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import tyro

from tacbpm import zoo
from tacbpm.cli._run import USER_ERRORS
from tacbpm.config_io import env_cfg_from_dict

if TYPE_CHECKING:
    from tensordict import TensorDict
    from torch import Tensor

    from tacbpm_tasks import PlayViewer, TaskEnv


@dataclass(kw_only=True)
class PlayArgs:
    """Run and show a policy, or replay a recording."""

    task: str = "InHandAnyPose"
    """Registered task id (ignored with --checkpoint: the checkpoint's task is used)."""
    object: str | None = None
    """Object(s) to show (default: the checkpoint's, else the task's)."""
    checkpoint: str | None = None
    """Policy checkpoint or prior bundle; without one the policy is zero/random actions."""
    robot: str | None = None
    """Your hand's HandSpec YAML (without --checkpoint): look at the mounted hand, its pads and its cached grasps
    before training (a checkpoint carries its own hand)."""
    policy: Literal["trained", "hold", "zero", "random"] = "trained"
    """Initial policy source (switchable in the page); 'hold' keeps the current servo targets."""
    bundle_mode: Literal["encoder", "prior"] = "encoder"
    """Prior bundles: goal-conditioned encoder mean, or the goal-free prior mean."""
    num_envs: int = 1
    """Simulated worlds."""
    worlds: int = 1
    """Worlds shown side by side."""
    device: str = "cpu"
    """cpu or cuda:N."""
    seed: int = 0
    """Environment seed."""
    host: str = "127.0.0.1"
    """Interface the viewer binds to (0.0.0.0 for every interface)."""
    port: int = 8080
    """Port of the viewer."""
    headless: bool = False
    """Serve the page without opening a browser."""
    record: str | None = None
    """Write the rollout to this MCAP file."""
    replay: str | None = None
    """Replay this rollout MCAP instead of simulating."""
    steps: int = 0
    """Control steps to run (0: until interrupted)."""
    realtime: bool = True
    """Pace the loop at the control rate (20 Hz)."""
    video: str | None = None
    """Also render the shown worlds offscreen into this .mp4 or .gif (MuJoCo's renderer, EGL; works on CPU)."""
    video_worlds: str = "0"
    """Comma list of the worlds side by side in the video."""
    video_size: tuple[int, int] = (480, 360)
    """Width and height [px] of each world in the video (the taxel grids, when on, come beside it)."""
    video_hand_alpha: float = 1.0
    """Opacity of the hand in the video (e.g. 0.4: see the object inside the fingers)."""
    taxels: bool = False
    """Turn on the fingertip taxel grids (env.tactile.taxels, the default grid) if the environment has none."""


def _env_cfg(args: PlayArgs) -> object:
    import tacbpm_tasks
    from tacbpm.eval.policy import checkpoint_config
    from tacbpm_tasks import resolve_objects

    if args.checkpoint and args.robot:
        raise ValueError("--robot is for looking at a hand without a policy; a --checkpoint carries its own hand")
    if args.checkpoint:
        config = checkpoint_config(args.checkpoint)
        cfg = env_cfg_from_dict(config["env"], what=f"{args.checkpoint} env config")
        if args.object:
            cfg.scene.objects = resolve_objects(args.object)
    else:
        objects = resolve_objects(args.object) if args.object else tacbpm_tasks.get_task(args.task).default_objects
        cfg = tacbpm_tasks.load_env_cfg(args.task, objects=objects)
        if args.robot:
            cfg.scene.robot = tacbpm_tasks.load_hand_spec(args.robot)
    cfg.scene.num_envs, cfg.scene.device, cfg.scene.seed = args.num_envs, args.device, args.seed
    if args.taxels and cfg.tactile.taxels is None:
        cfg.tactile.taxels = tacbpm_tasks.TaxelCfg()
    return tacbpm_tasks.evaluation_setting(cfg)


def _frame(env: TaskEnv) -> dict:
    """The current step as numpy arrays (:meth:`TaskEnv.snapshot`)."""
    return {k: v.detach().cpu().numpy() for k, v in env.snapshot().items()}


def _record(recorder: object, step: int, sim_time: float, env: object) -> None:
    """One step into the recording: the arrays of :func:`_frame`, and the first worlds' grids as images."""
    from tacbpm_tasks import taxel_panel

    frame = _frame(env)
    recorder.step(step, sim_time, **frame)
    for w, grids in enumerate(frame.get("taxels", [])[: recorder.image_worlds]):
        recorder.image(f"/rollout/taxels/world_{w}", sim_time, taxel_panel(grids, cell=8))


class VideoSink:
    """Collects offscreen frames of some worlds while the loop runs and writes them at the end (``--video``)."""

    def __init__(self, env: object, args: PlayArgs) -> None:
        from tacbpm_tasks import VideoRenderer

        worlds = tuple(int(w) for w in args.video_worlds.split(",") if w.strip())
        self.path, self.env, self.fps = args.video, env, 1.0 / env.cfg.sim.control_dt
        self.renderer = VideoRenderer(
            env, worlds=worlds, width=args.video_size[0], height=args.video_size[1], hand_alpha=args.video_hand_alpha
        )
        self.frames: list = []
        self.counts = {w: {"success": 0, "time_out": 0, "drop": 0} for w in worlds}

    def outcome(self, world: int, kind: str) -> None:
        """Count an episode's end (``success``, ``time_out``, ``drop``) of a shown world."""
        if world in self.counts:
            self.counts[world][kind] += 1

    def frame(self, *, live: bool = True) -> None:
        """Render the current state; ``live=False`` (replays) has no status lines and no contact arrows."""
        from tacbpm_tasks import status_lines

        text = [status_lines(self.env, w, self.counts[w]) if live else [] for w in self.renderer.worlds]
        self.frames.append(self.renderer.render(text, contacts=live))

    def close(self) -> None:
        """Write the file."""
        from tacbpm_tasks import write_video

        self.renderer.close()
        if self.frames:
            write_video(self.path, self.frames, self.fps)
            print(f"wrote {len(self.frames)} frames to {self.path}")


def play(args: PlayArgs) -> int:
    """Simulate and show; returns the number of control steps run."""
    import torch

    import tacbpm_tasks
    from tacbpm.config_io import to_plain
    from tacbpm.eval.policy import load_policy
    from tacbpm.logging.rollout import RolloutWriter
    from tacbpm.runners.checkpoint import env_signature
    from tacbpm_tasks import PlayViewer

    cfg = _env_cfg(args)
    env = tacbpm_tasks.make_from_cfg(cfg)
    trained = None
    if args.checkpoint:
        trained, what = load_policy(
            args.checkpoint, env.get_observations(), env_signature(env), env.device, bundle_mode=args.bundle_mode
        )
        print(f"policy: {what} from {args.checkpoint}")
    viewer = PlayViewer(env, host=args.host, port=args.port, worlds=args.worlds, has_policy=trained is not None)
    if args.policy != "trained" or trained is None:
        viewer.policy_mode = args.policy if args.policy != "trained" else "hold"
    video = VideoSink(env, args) if args.video else None
    print(f"viewer: {viewer.url}", flush=True)
    if not args.headless:
        webbrowser.open(viewer.url)
    recorder = None
    if args.record:
        recorder = RolloutWriter(
            args.record,
            {
                "env": to_plain(cfg),
                "joint_names": list(env.hand.joint_names),
                "joint_coords": env.hand_coords.tolist(),
                "fingertips": list(env.hand.fingertip_bodies),
                "dt": cfg.sim.control_dt,
            },
        )
    gen = torch.Generator(device=env.device).manual_seed(args.seed)
    obs, step, sim_time, outcomes = env.get_observations(), 0, 0.0, []
    if recorder is not None:
        _record(recorder, 0, 0.0, env)  # the state the first action sees
    try:
        while viewer.is_running() and (args.steps == 0 or step < args.steps):
            tick = time.time()
            obs = _viewer_requests(viewer, env, obs)
            if viewer.should_step():
                with torch.inference_mode():
                    obs, _, dones, extras = env.step(_actions(viewer, env, trained, obs, gen))
                step += 1
                sim_time += cfg.sim.control_dt
                if recorder is not None:
                    _record(recorder, step, sim_time, env)
                for w in dones.nonzero().squeeze(-1).tolist():
                    outcomes.append(_episode_end(step, w, extras, viewer, video, recorder))
                if video is not None:
                    video.frame()
            rate = sum(outcomes[-50:]) / len(outcomes[-50:]) if outcomes else None
            viewer.render(sim_time, rate)
            if args.realtime:
                time.sleep(max(0.0, cfg.sim.control_dt - (time.time() - tick)))
    except KeyboardInterrupt:
        pass
    finally:
        if recorder is not None:
            recorder.close()
            print(f"recorded {step} steps to {args.record}")
        if video is not None:
            video.close()
        viewer.close()
    return step


def _viewer_requests(viewer: PlayViewer, env: TaskEnv, obs: TensorDict) -> TensorDict:
    """The viewer's reset and command buttons, applied to its shown world; returns the observations after them."""
    import torch

    from tacbpm_tasks import CommandEnv

    world = torch.arange(env.num_envs, device=env.device) == viewer.world
    if viewer.reset_requested:
        obs = env.reset_worlds(world)
        viewer.reset_requested = False
    if viewer.command is not None and isinstance(env, CommandEnv):
        env.set_command(world, viewer.command)
        viewer.command = None
    return obs


def _actions(viewer: PlayViewer, env: TaskEnv, trained: Callable | None, obs: TensorDict, gen: object) -> Tensor:
    """The actions of the viewer's policy mode: the trained policy, hold the targets, random, or zero."""
    import torch

    if viewer.policy_mode == "trained" and trained is not None:
        return trained(obs)
    if viewer.policy_mode == "hold":
        return env.normalize_joint(env.joint_target)
    if viewer.policy_mode == "random":
        return torch.rand(env.num_envs, env.num_actions, generator=gen, device=env.device) * 2 - 1
    return torch.zeros(env.num_envs, env.num_actions, device=env.device)


def _episode_end(step: int, w: int, extras: dict, viewer: object, video: object, recorder: object) -> bool:
    """Report world ``w``'s finished episode to the viewer, the video, the recording and stdout; its success."""
    success, drop = bool(extras["success"][w]), bool(extras["drop"][w])
    length = int(extras["episode_length"][w])
    kind = "success" if success else "drop" if drop else "time_out"
    viewer.record_outcome(w, kind)
    if video is not None:
        video.outcome(w, kind)
    print(f"step {step}: world {w} {kind.replace('_', '-')} after {length} steps", flush=True)
    if recorder is not None:
        recorder.episode(step, w, success=success, drop=drop, length=length)
    return success


def replay(args: PlayArgs) -> int:
    """Drive the viewer from a rollout recording; returns the number of frames shown."""
    import numpy as np

    import tacbpm_tasks
    from tacbpm.logging.rollout import read_rollout, rollout_is_complete
    from tacbpm_tasks import PlayViewer

    config, steps, episodes = read_rollout(args.replay)
    if not rollout_is_complete(args.replay):
        print(
            f"tacbpm-play: warning: {args.replay} ends early (cut off after {len(steps)} frames, e.g. by a crash); "
            "replaying what it holds",
            file=sys.stderr,
        )
    cfg = env_cfg_from_dict(config["env"], what=f"{args.replay} env config")
    cfg.scene.device = args.device
    env = tacbpm_tasks.make_from_cfg(cfg)
    viewer = PlayViewer(env, host=args.host, port=args.port, worlds=args.worlds, has_policy=False)
    print(f"viewer: {viewer.url} ({len(steps)} frames, {len(episodes)} episodes)", flush=True)
    if not args.headless:
        webbrowser.open(viewer.url)
    video = VideoSink(env, args) if args.video else None
    shown = 0
    try:
        for frame in steps:
            if not viewer.is_running() or (args.steps and shown >= args.steps):
                break
            while not viewer.should_step() and viewer.is_running():
                time.sleep(0.02)
            viewer.show_joint_q(np.asarray(frame["joint_q"], dtype=np.float32), frame["time"])
            if video is not None:
                env.show_snapshot(frame)
                video.frame(live=False)
            shown += 1
            if args.realtime:
                time.sleep(config.get("dt", 0.05))
    except KeyboardInterrupt:
        pass
    finally:
        if video is not None:
            video.close()
        viewer.close()
    return shown


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-play``."""
    args = tyro.cli(PlayArgs, prog="tacbpm-play", args=sys.argv[1:] if argv is None else argv, description=__doc__)
    if args.video:
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen OpenGL, read when mujoco is first imported
    try:
        if args.checkpoint:
            args.checkpoint = zoo.resolve(args.checkpoint)
        if args.replay:
            replay(args)
        else:
            play(args)
    except USER_ERRORS as err:
        print(f"tacbpm-play: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
