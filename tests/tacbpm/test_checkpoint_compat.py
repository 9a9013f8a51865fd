"""Checkpoints written by earlier code keep loading and resuming: one tiny run of each kind, made by f302a6a.

``data/checkpoints_f302a6a/`` holds four run folders written by the code of commit f302a6a (before the one
algorithm interface): a PPO teacher, two batched teachers, a distillation (with its ``prior.pt``) from them
and a downstream policy on that prior; how they were made is in its ``README.md``. Each resumes for one more
iteration under today's code, and the prior bundle and the per-teacher files load as they are.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tacbpm.checkpoints import read_checkpoint
from tacbpm.cli import distill as distill_cli
from tacbpm.cli import train as train_cli
from tacbpm.config_io import env_cfg_from_dict
from tacbpm.models.latent_controller import LatentController

DATA = Path(__file__).parent / "data" / "checkpoints_f302a6a"
MADE_IN = "/tmp/fx_f302a6a"
"""Where the runs were made: their configs record their inputs (teachers, prior) by absolute path."""
RUNS = {"ppo": "ppo", "multi_teacher": "teachers", "distillation": "distill", "ppo_downstream": "downstream"}
"""Checkpoint kind -> the log root of its run (``<root>/InHandAnyPose/<stamp>[_<name>]/``)."""


def run_of(root: Path, kind: str) -> Path:
    (run,) = (root / RUNS[kind] / "InHandAnyPose").iterdir()
    return run


@pytest.fixture
def runs(tmp_path) -> Path:
    """The four runs copied to ``tmp_path``, their recorded paths moved with them (as a user moving a folder)."""
    root = tmp_path / "fx"
    shutil.copytree(DATA, root)
    for config in root.glob("*/InHandAnyPose/*/config.yaml"):
        config.write_text(config.read_text().replace(MADE_IN, str(root)))
    return root


@pytest.mark.parametrize("kind", list(RUNS))
def test_a_run_of_the_earlier_code_resumes(runs, kind):
    run = run_of(runs, kind)
    first = read_checkpoint(run / "model_0.pt")
    main = distill_cli.main if kind == "distillation" else train_cli.main
    assert main(["--resume", str(run), "--max-iterations", "2", "--no-progress"]) == 0
    second = read_checkpoint(run / "model_1.pt")
    assert second["kind"] == first["kind"] == kind.removesuffix("_downstream")
    # the same entries (rsl_rl's runner reads ``infos``, for one), and since then the card the save was made on
    assert second.keys() == first.keys() | {"card"} and second["card"] == "CPU"
    assert (second["iter"], second["env_steps"]) == (1, 2 * first["env_steps"])
    # the same run, continued: the same config once fields added since take their defaults (e.g. the delays)
    cfg = [env_cfg_from_dict(c["config"]["env"], what="the run's config") for c in (first, second)]
    assert cfg[0] == cfg[1]
    if kind == "multi_teacher":  # the per-teacher files are rewritten in the same layout
        for name in first["teachers"]:
            ours = read_checkpoint(run / f"teacher_{name}.pt", kinds=("ppo",))
            theirs = read_checkpoint(run_of(DATA, kind) / f"teacher_{name}.pt", kinds=("ppo",))
            assert ours.keys() == theirs.keys() | {"card"}
            assert ours["actor_state_dict"].keys() == theirs["actor_state_dict"].keys()


def test_the_earlier_prior_bundle_loads():
    controller, meta = LatentController.load_bundle(run_of(DATA, "distillation") / "prior.pt")
    assert controller.dims["action"] == 22 and meta["teachers"].keys() == {"sphere_0.3", "sphere_0.5"}
