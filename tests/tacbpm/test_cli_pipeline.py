"""CLI smoke tests on CPU: eight tiny teachers -> distillation -> downstream variants -> evaluation."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from tacbpm.config import AgentCfg
from tacbpm.config_io import from_plain
from tacbpm.logging import read_scalars
from tacbpm.models.latent_controller import LatentController
from tacbpm.runners.variants import resolve_agent


def cli(module, *args):
    run = subprocess.run([sys.executable, "-m", f"tacbpm.cli.{module}", *args], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    return run


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipe")
    runs = str(root / "runs")
    cli(
        "train",
        "--teachers",
        "spheres",
        "--num-envs",
        "16",
        "--max-iterations",
        "1",
        "--no-progress",
        "--log-root",
        runs,
        "--name",
        "teachers",
    )
    (teachers,) = (root / "runs" / "InHandAnyPose").glob("*_teachers")
    cli(
        "distill",
        "--teachers",
        str(teachers),
        "--num-envs",
        "16",
        "--max-iterations",
        "2",
        "--no-progress",
        "--log-root",
        runs,
        "--name",
        "prior",
    )
    (distill,) = (root / "runs" / "InHandAnyPose").glob("*_prior")
    return root, teachers, distill


def test_relative_teachers_and_meshes_are_recorded_as_the_files_they_are(pipeline, tmp_path, monkeypatch):
    """Was: a run that named them relative to its directory could only be resumed from that directory."""
    from tacbpm.cli.distill import parse_args
    from tacbpm_tasks import resolve_objects

    _, teachers, _ = pipeline
    monkeypatch.chdir(teachers.parent)
    args, _ = parse_args(["--teachers", teachers.name, "--num-envs", "16"])
    assert args.teachers.split(",")[0] == str(teachers / "teacher_sphere_0.3.pt")
    monkeypatch.chdir(tmp_path)
    assert resolve_objects("mugs/mug.obj?mass=0.1,block_03") == (f"{tmp_path}/mugs/mug.obj?mass=0.1", "block_03")


def test_distillation_writes_a_reloadable_bundle_and_its_metrics(pipeline):
    _, _, distill = pipeline
    model, meta = LatentController.load_bundle(distill / "prior.pt")
    assert meta["obs_dims"]["student"] == 192 and len(meta["teachers"]) == 8
    assert model.latent_dim == 16 and model.dims["action"] == 22
    scalars = read_scalars(distill / "log.mcap")
    for tag in (
        "Distill/action_mse",
        "Distill/kl",
        "Distill/smoothness",
        "Distill/beta",
        "Distill/sphere_0.3/student_teacher_action_mse",
    ):
        assert sorted(scalars[tag]) == [0, 1], tag


@pytest.mark.parametrize(
    "variant",
    # main in the default suite; the other variants' configs are unit-tested (test_residual_latent, test_config)
    ["main", pytest.param("frozen-decoder", marks=pytest.mark.slow), pytest.param("scratch", marks=pytest.mark.slow)],
)
def test_downstream_variants_train_and_evaluate(pipeline, variant):
    root, _, distill = pipeline
    runs = str(root / f"runs_{variant}")
    cli(
        "train",
        "--object",
        "block_03",
        "--num-envs",
        "8",
        "--max-iterations",
        "2",
        "--no-progress",
        "--log-root",
        runs,
        "--variant",
        variant,
        *(["--prior", str(distill / "prior.pt")] if variant != "scratch" else []),
    )
    (ckpt,) = (root / f"runs_{variant}" / "InHandAnyPose").glob("*/model_1.pt")
    payload = torch.load(ckpt, weights_only=False)
    assert payload["config"]["variant"] == variant
    # the run's config.yaml is the config it trained with: the variant's resolved agent, as the checkpoint has it
    saved = yaml.safe_load((ckpt.parent / "config.yaml").read_text())
    assert saved["agent"] == payload["config"]["agent"]
    agent = from_plain(AgentCfg, saved["agent"], what="config.yaml")
    assert resolve_agent(variant, agent) == agent and agent.actor_obs == ("student", "goal")
    cli(
        "eval",
        "--checkpoint",
        str(ckpt),
        "--objects",
        "block_03",
        "--episodes",
        "4",
        "--num-envs",
        "4",
        "--out",
        str(root / "results"),
        "--name",
        variant,
    )
    assert (root / "results" / f"{variant}.md").is_file()


# ~61 s on 2 cores (the AxisRotation env, rewards, commands and host reads stay in the default suite)
@pytest.mark.slow
def test_axis_rotation_trains_on_the_in_hand_prior_and_evaluates(pipeline):
    root, _, distill = pipeline
    runs = str(root / "runs_axis")
    cli(
        "train",
        "--task",
        "AxisRotation",
        "--object",
        "block_03",
        "--num-envs",
        "8",
        "--max-iterations",
        "1",
        "--no-progress",
        "--log-root",
        runs,
        "--prior",
        str(distill / "prior.pt"),
    )
    (ckpt,) = (root / "runs_axis" / "AxisRotation").glob("*/model_0.pt")
    cli(
        "eval",
        "--checkpoint",
        str(ckpt),
        "--objects",
        "block_03",
        "--episodes",
        "2",
        "--num-envs",
        "2",
        "--out",
        str(root / "results"),
        "--name",
        "axis",
    )
    md = (root / "results" / "axis.md").read_text()
    assert md.splitlines()[2].startswith("| Object | policy |") and "| block_03 |" in md
    rows = (root / "results" / "axis.csv").read_text().splitlines()
    assert len(rows) == 1 + 6  # one row per signed command


def test_pipeline_tool_records_stages_and_skips_finished_ones(tmp_path, capsys):
    out = tmp_path / "pipe"
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.pipeline",
        "--preset",
        "tiny",
        "--out",
        str(out),
        "--stop-after",
        "teachers",
    ]
    # the first run from tmp_path with a relative --out; the reruns below name it absolute from another directory
    relative = [*cmd[:6], "pipe", *cmd[7:]]
    first = subprocess.run(relative, capture_output=True, text=True, cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    import yaml

    state = yaml.safe_load((out / "pipeline.yaml").read_text())
    assert state["preset"] == "tiny" and (Path(state["runs"]["teachers"]) / "model_1.pt").exists()
    assert Path(state["runs"]["teachers"]).is_absolute() and state["seed"] == 0  # was: relative to the first's cwd
    from tacbpm.cli import pipeline as pipeline_cli

    def pipeline(argv):  # the calls that train nothing run in this process (a subprocess each cost seconds)
        code = pipeline_cli.main(argv[3:])
        out = capsys.readouterr()
        return code, out.out, out.err

    code, stdout, _ = pipeline(cmd)
    assert code == 0 and "[teachers] done" in stdout  # was: trained again, under this directory
    code, _, stderr = pipeline([*cmd[:4], "fast", *cmd[5:]])
    assert code != 0 and "started with preset 'tiny'" in stderr
    code, _, stderr = pipeline([*cmd, "--seed", "1"])  # was: priors of seed 1 on teachers of seed 0
    assert code == 2 and "started with --seed 0, not 1" in stderr
    old = state | {"runs": {"teachers": os.path.relpath(state["runs"]["teachers"], tmp_path)}}  # an earlier record
    (out / "pipeline.yaml").write_text(yaml.safe_dump(old))
    code, stdout, _ = pipeline(cmd)
    assert code == 0 and "[teachers] done" in stdout
    # trained teachers instead of the teachers stage; a folder without the eight teachers is refused
    given = [*cmd[:6], str(tmp_path / "given"), "--stop-after", "teachers", "--teachers", state["runs"]["teachers"]]
    code, stdout, stderr = pipeline(given)
    assert code == 0 and "[teachers] given" in stdout, stderr[-2000:]
    assert yaml.safe_load((tmp_path / "given" / "pipeline.yaml").read_text())["teachers_given"] is True
    assert not (tmp_path / "given" / "runs").exists()  # nothing trained
    code, _, stderr = pipeline([*given[:-1], str(tmp_path)])
    assert code != 0 and "--teachers" in stderr
    code, _, stderr = pipeline(given[:-2])  # a rerun must not train teachers
    assert code != 0 and "pass --teachers" in stderr
    run = Path(state["runs"]["teachers"])
    run.rename(run.with_name("moved"))  # a finished stage's folder gone: said, not trained again
    code, _, stderr = pipeline(cmd)
    assert code == 2 and f"records stage 'teachers' at {run}, which is not there" in stderr


@pytest.mark.slow  # 47 s; the taxel controller, bundle, actor and export pieces are unit-tested (test_taxel_controller)
def test_a_taxel_prior_distils_trains_evaluates_and_exports_with_the_grids(pipeline):
    """``--model.tactile taxels`` end to end: distil, one downstream run, evaluation, ONNX with a ``taxels`` input."""
    import numpy as np
    import onnxruntime as ort

    import tacbpm_tasks
    from tacbpm.cli import export
    from tacbpm.config_io import env_cfg_from_dict
    from tacbpm.eval.policy import load_policy
    from tacbpm.runners.checkpoint import env_signature

    root, teachers, _ = pipeline
    runs = str(root / "runs_taxels")
    common = ["--no-progress", "--log-root", runs]
    cli("distill", "--teachers", str(teachers), "--num-envs", "16", "--max-iterations", "2", "--model.tactile",
        "taxels", "--name", "prior_taxels", *common)  # fmt: skip
    (distill,) = (root / "runs_taxels" / "InHandAnyPose").glob("*_prior_taxels")
    model, meta = LatentController.load_bundle(distill / "prior.pt")
    assert model.dims["taxels"] == [5, 10, 7] and model.obs_groups == ["student", "student_taxels"]
    assert meta["obs_dims"]["student"] == 192 and meta["config"]["env"]["tactile"]["taxels"]["rows"] == 10
    cli("train", "--object", "block_03", "--num-envs", "8", "--max-iterations", "2", "--prior",
        str(distill / "prior.pt"), "--name", "main_taxels", *common)  # fmt: skip
    (ckpt,) = (root / "runs_taxels" / "InHandAnyPose").glob("*_main_taxels/model_1.pt")
    payload = torch.load(ckpt, weights_only=False)
    assert payload["obs_groups"]["actor"] == ["student", "student_taxels", "goal"]
    assert payload["config"]["env"]["tactile"]["taxels"] is not None  # the env got the prior's grids
    cli("eval", "--checkpoint", str(ckpt), "--objects", "block_03", "--episodes", "2", "--num-envs", "2",
        "--out", str(root / "results"), "--name", "main_taxels")  # fmt: skip
    assert (root / "results" / "main_taxels.md").is_file()
    # both the bundle (prior mean) and the downstream policy export with the grids as an input
    cfg = env_cfg_from_dict(payload["config"]["env"], what="checkpoint")
    cfg.scene.num_envs, cfg.scene.device, cfg.scene.objects = 1, "cpu", ("block_03",)
    for source, name in ((distill / "prior.pt", "prior"), (ckpt, "main")):
        out = root / f"{name}_taxels.onnx"
        assert export.main(["--checkpoint", str(source), "--out", str(out)]) == 0
        sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
        inputs = [i.name for i in sess.get_inputs()]
        assert inputs[-1] == "taxels" and ("goal" in inputs) == (name == "main")  # the prior mean reads no goal
        env = tacbpm_tasks.make_from_cfg(cfg)
        obs = env.get_observations()
        policy, _ = load_policy(source, obs, env_signature(env), "cpu", bundle_mode="prior")
        frames, worst, pressed = [], 0.0, 0.0
        for _ in range(8):
            frames = [*(frames or [None] * 3)[1:], (env.joint_pos.clone(), env.joint_target.clone(),
                      env.scene.tactile_force.clone(), env.scene.tactile_position.clone())]  # fmt: skip
            frames = [f if f is not None else frames[-1] for f in frames]
            feeds = {k: torch.stack([f[i] for f in frames], 1).numpy() for i, k in
                     enumerate(("joint_pos", "prev_targets", "pad_force", "pad_position"))}  # fmt: skip
            feeds["goal"], feeds["taxels"] = obs["goal"].numpy(), env.tactile_taxels.numpy()
            feeds = {k: v for k, v in feeds.items() if k in inputs}
            pressed = max(pressed, float(env.tactile_taxels[..., 0].sum()))
            target = sess.run(["target"], feeds)[0]
            with torch.inference_mode():
                obs, _, dones, _ = env.step(policy(obs))
            if dones.any():
                break
            worst = max(worst, float(np.abs(target - env.joint_target.numpy()).max()))
        assert worst <= 1e-5, name
        assert pressed > 0, "the grids never saw contact: the parity check says nothing about them"


class FakeStages:
    """``Pipeline.stage`` without training: each stage sleeps, leaves a checkpoint file and records when it ran."""

    def __init__(self, fail: dict | None = None):
        self.spans, self.fail = {}, fail or {}

    def __call__(self, pipe, name, module, args, budget_flag):
        import time

        start = time.monotonic()
        time.sleep(0.3)
        self.spans[name] = (start, time.monotonic())
        if name in self.fail:
            raise self.fail[name]
        run = pipe.out / "runs" / name
        run.mkdir(parents=True, exist_ok=True)
        (run / "model_1.pt").touch()
        return run

    def most_at_once(self):
        edges = sorted([(s, 1) for s, _ in self.spans.values()] + [(e, -1) for _, e in self.spans.values()])
        running = most = 0
        for _, step in edges:
            running += step
            most = max(most, running)
        return most


@pytest.mark.parametrize("jobs", [1, 3, 6])
def test_jobs_run_the_downstream_stages_at_once_and_give_the_same_policies(tmp_path, monkeypatch, jobs):
    from tacbpm.cli import pipeline as pipeline_cli

    fake = FakeStages()
    monkeypatch.setattr(pipeline_cli.Pipeline, "stage", lambda self, *a: fake(self, *a))
    pipe = pipeline_cli.Pipeline(pipeline_cli.PipelineArgs(out=str(tmp_path / "p"), jobs=jobs))
    policies = pipe.downstream(tmp_path / "prior.pt")
    assert list(policies) == list(pipeline_cli.DOWNSTREAM)
    for variant, per in policies.items():
        assert {o: Path(c).parent.name for o, c in per.items()} == {o: f"{variant}_{o}" for o in per}
    assert len(fake.spans) == 6 and fake.most_at_once() == jobs
    fake.spans.clear()
    priors = pipe.priors(tmp_path / "teachers")
    assert list(priors) == ["prior", "prior_no_tactile"] and fake.most_at_once() == min(jobs, 2)


def test_a_failed_stage_lets_the_ones_beside_it_finish_and_a_signal_stop_is_raised_first(tmp_path, monkeypatch):
    from tacbpm.cli import pipeline as pipeline_cli

    failed = subprocess.CalledProcessError(1, "tacbpm-train (stage 'main_multi')")
    fake = FakeStages(fail={"main_multi": failed})
    monkeypatch.setattr(pipeline_cli.Pipeline, "stage", lambda self, *a: fake(self, *a))
    pipe = pipeline_cli.Pipeline(pipeline_cli.PipelineArgs(out=str(tmp_path / "p"), jobs=2))
    with pytest.raises(subprocess.CalledProcessError) as err:
        pipe.downstream(tmp_path / "prior.pt")
    assert err.value is failed and len(fake.spans) == 6  # every stage ran to its end
    stop = pipeline_cli.PipelineStopped(signal.SIGTERM, "scratch_multi")
    fake = FakeStages(fail={"main_multi": failed, "scratch_multi": stop})
    monkeypatch.setattr(pipeline_cli.Pipeline, "stage", lambda self, *a: fake(self, *a))
    with pytest.raises(pipeline_cli.PipelineStopped) as err:
        pipe.downstream(tmp_path / "prior.pt")
    assert err.value is stop
    code = pipeline_cli.main(["--out", str(tmp_path / "q"), "--jobs", "0"])
    assert code == 2
