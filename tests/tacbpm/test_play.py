"""tacbpm-play: the viewer serves its page, renders the hand in a real browser, and rollouts replay exactly."""

import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import newton
import numpy as np
import pytest
import torch

import tacbpm_tasks
from tacbpm.logging.rollout import read_rollout

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.play",
        "--object",
        "sphere_1.0",
        "--policy",
        "zero",
        "--headless",
        "--port",
        str(port),
        "--steps",
        "1000000",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 300
    while time.time() < deadline:
        try:
            urllib.request.urlopen(url, timeout=2)
            break
        except OSError:
            assert proc.poll() is None, proc.stdout.read()[-3000:]
            time.sleep(1.0)
    yield url
    proc.terminate()
    proc.wait(timeout=30)


def test_server_serves_the_viewer_page(server):
    html = urllib.request.urlopen(server, timeout=10).read().decode()
    assert "<html" in html.lower() and "script" in html.lower()
    assert "<title>Viser</title>" in html  # viser's client, not some other page on the port


def hand_pixels(path, box):
    """Pixels of the links' colour (rgba 0.22 0.42 0.85, shaded) inside the 3-D canvas, left of the GUI panel."""
    from PIL import Image

    x, y, w, h = box
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    region = img[int(y) : int(y + h), int(x) : int(x + w) - 380]  # the panel has blue buttons of its own
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    return int(((b > 140) & (b > r + 50) & (g < 150) & (r < 120)).sum())


def triad_axes(path, box):
    """Separate red (x) and green (y) axis strokes in the canvas: (red strokes, green strokes).

    The orientation gizmo in the canvas' bottom-left corner and the GUI panel are left out.
    """
    from PIL import Image
    from scipy import ndimage

    x, y, w, h = box
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    region = img[int(y) : int(y + h) - 100, int(x) : int(x + w) - 380]
    r, g, b = region[..., 0], region[..., 1], region[..., 2]

    def strokes(mask):
        labels, n = ndimage.label(mask)
        sizes = ndimage.sum(mask, labels, range(1, n + 1)) if n else []
        return int((np.asarray(sizes) >= 8).sum())

    return strokes((r > 150) & (g < 80) & (b < 80)), strokes((g > 130) & (r < 110) & (b < 110))


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (the README's set-up installs it)")
def test_browser_renders_the_hand_inside_the_3d_canvas(server, tmp_path):
    from playwright.sync_api import sync_playwright

    shot, count = tmp_path / "play.png", 0
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=[
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(server)
        page.wait_for_selector("canvas", timeout=120_000)
        box = page.eval_on_selector(
            "canvas", "c => {const r = c.getBoundingClientRect(); return [r.x, r.y, r.width, r.height];}"
        )
        deadline = time.time() + 120  # software WebGL on a busy CPU: the scene can take a while to arrive
        while time.time() < deadline:
            time.sleep(5)
            page.screenshot(path=str(shot))
            count = hand_pixels(shot, box)
            red, green = triad_axes(shot, box)
            if count > 2000 and max(red, green) >= 2:
                break
        browser.close()
    assert count > 2000, f"only {count} hand-coloured pixels in the canvas (screenshot: {shot})"
    # the object's and the goal's triads: two x (or y) axes in two places (the goal ghost is beside the object)
    assert max(red, green) >= 2, f"{red} red and {green} green axis strokes: both triads are not drawn ({shot})"


def play(capsys, *argv: str) -> str:
    """``tacbpm-play --headless --no-realtime`` in this process (a fresh port); returns what it printed."""
    from tacbpm.cli import play as play_cli

    code = play_cli.main(["--headless", "--no-realtime", "--port", str(free_port()), *argv])
    out = capsys.readouterr()
    assert code == 0, out.out[-2000:] + out.err[-3000:]
    return out.out


def test_record_then_replay_reproduces_the_poses(tmp_path, capsys):
    path = tmp_path / "rollout.mcap"
    flags = ["--object", "sphere_0.5", "--policy", "random", "--num-envs", "2", "--steps", "25"]
    play(capsys, *flags, "--record", str(path))
    config, steps, _ = read_rollout(path)
    assert len(steps) == 26 and np.asarray(steps[0]["joint_q"]).shape == (2, 29)  # the initial state + 25 steps
    assert np.asarray(steps[0]["tactile_position"]).shape == (2, 5, 3)
    # replay path: joint coordinates -> forward kinematics -> the recorded object poses
    from tacbpm.config_io import env_cfg_from_dict

    env = tacbpm_tasks.make_from_cfg(env_cfg_from_dict(config["env"], what="rollout"))
    for frame in (steps[0], steps[12], steps[-1]):
        env.scene.joint_q[:] = torch.as_tensor(np.asarray(frame["joint_q"], dtype=np.float32))
        newton.eval_fk(env.scene.model, env.scene.state_0.joint_q, env.scene.state_0.joint_qd, env.scene.state_0)
        env._update_kinematics()
        pose = torch.cat((env.object_pos, env.object_quat), -1).numpy()
        assert np.allclose(pose, np.asarray(frame["object_pose"]), atol=2e-5)
    assert "26 frames" in play(capsys, "--replay", str(path))
    # the same recording as a video of both worlds side by side
    video = tmp_path / "replay.gif"
    flags = ["--video", str(video), "--video-worlds", "0,1", "--video-size", "96", "72", "--steps", "6"]
    assert "wrote 6 frames" in play(capsys, "--replay", str(path), *flags)
    from PIL import Image

    gif = Image.open(video)
    assert gif.size == (192, 72) and gif.n_frames == 6


def test_taxel_grids_are_recorded_as_arrays_and_foxglove_images_and_replay_into_the_video(tmp_path, capsys):
    import base64

    from mcap.reader import make_reader

    path = tmp_path / "taxels.mcap"
    play(capsys, "--object", "sphere_1.0", "--policy", "hold", "--taxels", "--num-envs", "2", "--steps", "4",
         "--record", str(path))  # fmt: skip
    _, steps, _ = read_rollout(path)
    grids = np.asarray(steps[-1]["taxels"])
    assert grids.shape == (2, 5, 10, 7, 3) and grids[..., 0].sum() > 0  # the held sphere presses the pads
    with open(path, "rb") as f:
        images = [(s.name, c.topic, m) for s, c, m in make_reader(f).iter_messages() if "taxels/" in c.topic]
    assert {t for _, t, _ in images} == {"/rollout/taxels/world_0", "/rollout/taxels/world_1"}
    assert {name for name, _, _ in images} == {"foxglove.RawImage"} and len(images) == 2 * 5  # initial + 4 steps
    msg = __import__("json").loads(images[-1][2].data)
    assert msg["encoding"] == "rgb8" and msg["step"] == 3 * msg["width"]
    assert len(base64.b64decode(msg["data"])) == msg["height"] * msg["width"] * 3
    # the replayed video shows the recorded grids beside the world (the config brings the grids back)
    video = tmp_path / "grids.gif"
    flags = ["--replay", str(path), "--video", str(video), "--video-size", "96", "160", "--steps", "3"]
    assert "wrote 3 frames" in play(capsys, *flags)
    from PIL import Image

    frame = np.asarray(Image.open(video).convert("RGB"))
    assert frame.shape[0] == 160 and frame.shape[1] > 96 + 40
    assert (frame[:, 96:].astype(int).sum(-1) > 300).sum() > 10  # the pressed taxels are bright


def test_the_viewer_shows_the_selected_world_grids_in_its_image_panel():
    from tacbpm_tasks import PlayViewer, TaxelCfg

    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_1.0",), num_envs=2, play=True)
    cfg.tactile.taxels = TaxelCfg()
    env = tacbpm_tasks.make_from_cfg(cfg)
    env.step(env.normalize_joint(env.joint_target))
    viewer = PlayViewer(env, port=free_port(), verbose=False)
    shown = []
    log_image = viewer.viewer.log_image
    viewer.viewer.log_image = lambda name, image, **kw: (shown.append((name, image)), log_image(name, image, **kw))
    try:
        viewer.world = 1
        viewer.render(0.05)
    finally:
        viewer.close()
    ((name, image),) = shown
    assert name == "taxels (world 1)" and image.ndim == 3 and image.shape[-1] == 3 and image.shape[1] > image.shape[0]


def test_a_users_hand_is_shown_and_recorded_before_any_training(repo_root, tmp_path, capsys):
    """``propose_palm_frame`` says to look at the mounted hand first: ``--robot`` mounts a HandSpec without a
    checkpoint (its joints, its pads, its cached grasps)."""
    path = tmp_path / "hand.mcap"
    robot = str(repo_root / "robots" / "leap16_hand" / "hand.yaml")
    play(capsys, "--robot", robot, "--object", "sphere_0.6", "--policy", "hold", "--steps", "3", "--record", str(path))
    config, steps, _ = read_rollout(path)
    spec = tacbpm_tasks.load_hand_spec(robot)
    assert config["joint_names"] == list(spec.joint_names) and len(config["joint_names"]) == 16
    assert np.asarray(steps[-1]["joint_targets"]).shape == (1, 16)
    from tacbpm.cli import play as play_cli

    code = play_cli.main(["--robot", robot, "--checkpoint", "zoo:teacher_sphere_0.5", "--headless", "--steps", "1"])
    assert code == 2 and "a --checkpoint carries its own hand" in capsys.readouterr().err
