"""The wheel is the product: built, installed into a fresh virtual environment and run from an empty folder.

Nothing of the checkout may be reached: presets by name, the robot and object assets, and the zoo by name
(``zoo:teacher_sphere_0.5``) come from the installed package. The fresh environment gets the wheel alone
(``--no-deps``) and reads its dependencies (torch, warp, newton, ...) from this environment's site-packages
through a ``.pth`` line, whose own ``.pth`` files (the checkout's editable install) Python does not run.
"""

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(bin folder of a fresh venv holding only the built wheel, an empty working folder, its environment)."""
    tmp = tmp_path_factory.mktemp("wheel")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", tmp / "dist", ROOT],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    (wheel,) = (tmp / "dist").glob("tacbpm-*.whl")
    venv.create(tmp / "venv", with_pip=False)
    bin_dir = tmp / "venv" / "bin"
    site = Path(
        subprocess.run([bin_dir / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                       capture_output=True, text=True, check=True).stdout.strip()
    )  # fmt: skip
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--target", site, wheel],
        capture_output=True, text=True,
    )  # fmt: skip
    assert install.returncode == 0, install.stderr
    (site / "_tacbpm_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    scripts = subprocess.run(  # console scripts of the wheel's entry points (pip --target writes none)
        [bin_dir / "python", "-c", SCRIPTS, bin_dir], capture_output=True, text=True
    )
    assert scripts.returncode == 0, scripts.stderr
    empty = tmp / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "TACBPM_ZOO", "TACBPM_ASSETS")}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env['PATH']}"
    return bin_dir, empty, env


SCRIPTS = """
import sys
from importlib.metadata import distribution
bin_dir = sys.argv[1]
for ep in distribution("tacbpm").entry_points.select(group="console_scripts"):
    module, func = ep.value.split(":")
    with open(f"{bin_dir}/{ep.name}", "w") as f:
        f.write(f"#!{bin_dir}/python\\nimport sys\\nfrom {module} import {func}\\nsys.exit({func}())\\n")
    import os; os.chmod(f"{bin_dir}/{ep.name}", 0o755)
"""


def run(installed, *argv, timeout=600):
    _, empty, env = installed
    return subprocess.run(argv, cwd=empty, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_installed_package_is_not_the_checkout(installed):
    bin_dir, _, _ = installed
    where = run(installed, bin_dir / "python", "-c", "import tacbpm, tacbpm_tasks; print(tacbpm.__file__)")
    assert where.returncode == 0, where.stderr
    assert str(ROOT) not in where.stdout and str(bin_dir.parent) in where.stdout, where.stdout


HELP_ALL = """
import contextlib, io, sys
from tacbpm.cli import distill, train
for preset in sys.argv[1:]:
    cli, argv = (distill, ["--teachers", "zoo:teacher_sphere_0.5"]) if preset.startswith("distill") else (train, [])
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        cli.main([*argv, "--preset", preset, "--help"])
    assert "--agent." in out.getvalue() or "--distill." in out.getvalue(), (preset, out.getvalue()[-500:])
"""


def test_every_shipped_preset_shows_its_help_from_an_empty_folder(installed):
    bin_dir, _, _ = installed
    done = run(installed, "tacbpm-train", "--preset", "teacher_sphere", "--help")  # the console script itself
    assert done.returncode == 0 and "--agent.learning-rate" in done.stdout, done.stderr[-2000:]
    presets = sorted(p.stem for p in (ROOT / "src" / "tacbpm" / "presets").glob("*.yaml"))
    done = run(installed, bin_dir / "python", "-c", HELP_ALL, *presets)
    assert done.returncode == 0, done.stderr[-2000:]


def test_a_tiny_run_and_the_zoo_teacher_from_an_empty_folder(installed):
    _, empty, _ = installed
    train = run(installed, "tacbpm-train", "--preset", "teacher_sphere", "--num-envs", "4", "--device", "cpu",
                "--max-iterations", "2", "--agent.num-steps-per-env", "4", "--no-progress")  # fmt: skip
    assert train.returncode == 0, train.stderr[-3000:]
    assert list((empty / "runs" / "InHandAnyPose").glob("*/model_1.pt"))
    done = run(installed, "tacbpm-eval", "--checkpoint", "zoo:teacher_sphere_0.5", "--objects", "sphere_0.5",
               "--episodes", "4", "--num-envs", "4")  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "| sphere_0.5 |" in (next((empty / "results").glob("*.md"))).read_text()


def test_a_users_hand_is_looked_at_before_training_from_an_empty_folder(installed):
    """``tacbpm-play --robot <yaml> --policy hold --video``: a user's own hand files (here a copy of the tendon-coupled
    test hand with its grasp cache) in a folder of their own, the installed wheel, no checkout."""
    import shutil

    _, empty, _ = installed
    shutil.copytree(ROOT / "robots" / "coupled_hand", empty / "my_hand")
    done = run(installed, "tacbpm-play", "--robot", "my_hand/hand.yaml", "--object", "sphere_0.6", "--policy",
               "hold", "--video", "look.mp4", "--steps", "10", "--headless", "--no-realtime")  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert (empty / "look.mp4").stat().st_size > 1000
    assert "no grasp cache" not in done.stderr  # the copied cache is found beside the copied hand
