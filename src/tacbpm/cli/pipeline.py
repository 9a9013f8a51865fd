"""``tacbpm-pipeline``: the whole in-hand pipeline, stage by stage, resumable.

    tacbpm-pipeline --preset tiny                          # every stage on CPU in minutes (the README's run)
    tacbpm-pipeline --preset fast --device cuda:0          # same protocol, ~1 h of one H100
    tacbpm-pipeline --preset paper --device cuda:0 --max-stage-seconds 540   # one <= 10-min slice per call
    tacbpm-pipeline --preset fast --device cuda:0 --teachers runs/InHandAnyPose/<teachers-run>  # trained teachers
    tacbpm-pipeline --preset tiny --device cuda:0 --jobs 6   # independent stages at once (one process each)

Stages: eight sphere teachers → the tactile prior and the no-tactile prior → downstream ``main``,
``frozen-decoder`` and ``scratch`` on block_03 and Multi → evaluation tables in ``<out>/results``.
``<out>/pipeline.yaml`` records each stage's run folder; a rerun skips finished stages and resumes the
unfinished one from its checkpoint, so a user with a time budget runs it piecewise
(``--max-stage-seconds`` bounds each stage's training time per call; rerun to continue). A stage is finished
when its newest checkpoint reached the run's budget (iterations, or env steps for the teacher preset).

A stage's run folder is recorded before its child process starts (``--run-dir``), and SIGINT/SIGTERM (Ctrl-C, a
scheduler's preemption) are forwarded to the child, which saves its iteration in flight; the pipeline waits
for it, records the state and exits with one line and 130/143, so a preemption never costs a stage.

``--jobs N`` runs stages that do not depend on each other at the same time, each its own process on the same
device: the two priors, then the six downstream runs (each of their output lines is printed with ``[<stage>]``
before it). At the tiny preset a stage is mostly its process's start (imports, kernel loads, graph capture), so
on a GPU the six downstream runs take about as long as one; a ``fast`` or ``paper`` stage fills a card on its own,
so keep ``--jobs 1`` there unless the card has room for several. A stage that fails lets the others running beside
it finish (their checkpoints are kept) before the pipeline stops with its error; a signal reaches every stage
running, each saves, and the rerun continues them all.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro
import yaml

from tacbpm import zoo
from tacbpm.checkpoints import latest_checkpoint
from tacbpm.config_io import load_yaml
from tacbpm.files import atomic_write
from tacbpm.runners.stop import ForwardedSignals, RunInterrupted
from tacbpm.runs import has_checkpoint, run_dir_name, run_finished

PRESETS = {
    #          teacher envs/its, distill envs/its, downstream envs/its, eval attempts/envs
    # (teacher None: the teachers_spheres preset's own worlds and env-step budget)
    "tiny": {"teacher": (16, 2), "distill": (16, 2), "downstream": (8, 2), "eval": (8, 8), "paper_cfg": False},
    "fast": {
        "teacher": None,
        "distill": (8192, 150),
        "downstream": (8192, 200),
        "eval": (1000, 1000),
        "paper_cfg": True,
    },
    "paper": {
        "teacher": (8192, 3000),
        "distill": (8192, 1500),
        "downstream": (8192, 3000),
        "eval": (1000, 1000),
        "paper_cfg": True,
    },
}
TASK = "InHandAnyPose"
"""The task of every stage (the run folders are ``<out>/runs/InHandAnyPose/<stamp>_<stage>``)."""
DOWNSTREAM = ("main", "frozen-decoder", "scratch")
DOWNSTREAM_OBJECTS = ("block_03", "multi")


@dataclass(kw_only=True)
class PipelineArgs:
    """Run (or continue) the in-hand pipeline."""

    preset: Literal["tiny", "fast", "paper"] = "tiny"
    """Sizes and budgets of every stage."""
    out: str = "runs/pipeline"
    """Pipeline folder (state file, run folders, results)."""
    device: str = "cpu"
    """cpu or cuda:N."""
    seed: int = 0
    """Seed of every stage."""
    max_stage_seconds: float = 0.0
    """Training time per stage and call (0: no limit); rerun to continue."""
    max_seconds: float = 0.0
    """Time for this call over all stages (0: no limit): a stage gets what is left, none starts with less
    than a minute left, and the evaluation needs two; rerun to continue."""
    stop_after: Literal["teachers", "prior", "downstream"] | None = None
    """Stop after this stage."""
    teachers: str | None = None
    """Trained teachers to use instead of the teachers stage: an eight-teacher run folder or a folder of
    ``teacher_<object>.pt`` files (``tools/zoo.py teachers``)."""
    jobs: int = 1
    """Stages run at once where they do not depend on each other (the two priors; the six downstream runs)."""


class PipelineStopped(Exception):  # noqa: N818 (it is what happened, not an error)
    """The pipeline stopped on a signal, during ``stage`` (before it started: ``before``; ``None``: between stages)."""

    def __init__(self, signum: int, stage: str | None, *, before: bool = False, saved: bool = True) -> None:
        self.signum, self.stage, self.before, self.saved = signum, stage, before, saved
        super().__init__(f"stopped by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        """128 + the signal's number, as a shell reports a process the signal ended (130, 143)."""
        return 128 + self.signum

    def line(self) -> str:
        """What the pipeline says last: where it stopped and how to continue."""
        if self.stage is None:
            return f"{self} between stages; rerun the same command to continue"
        if self.before:
            return f"{self} before stage '{self.stage}'; rerun the same command to continue"
        if self.stage == "eval":
            return f"{self} during the evaluation; rerun the same command to evaluate again"
        during = f"{self} during stage '{self.stage}'"
        if not self.saved:
            return f"{during} before its first checkpoint; rerun the same command to start it again"
        return f"{during}; its checkpoint is saved; rerun the same command to continue"


class Pipeline:
    """Stage bookkeeping in ``<out>/pipeline.yaml``."""

    def __init__(self, args: PipelineArgs, signals: ForwardedSignals | None = None) -> None:
        if args.jobs < 1:
            raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
        self.args, self.p = args, PRESETS[args.preset]
        self._lock = threading.RLock()  # the state file and its dicts, shared by --jobs' threads
        self.signals = signals or ForwardedSignals()
        self.out = Path(args.out).resolve()  # stage folders are recorded absolute: a rerun from anywhere finds them
        self.out.mkdir(parents=True, exist_ok=True)
        self.state_path = self.out / "pipeline.yaml"
        self.state = load_yaml(self.state_path) if self.state_path.exists() else {}
        if self.state.setdefault("preset", args.preset) != args.preset:
            raise ValueError(f"{self.out} was started with preset '{self.state['preset']}', not '{args.preset}'")
        if self.state.setdefault("seed", args.seed) != args.seed:
            raise ValueError(
                f"{self.out} was started with --seed {self.state['seed']}, not {args.seed}: its stages would mix "
                "seeds (use another --out for another seed)"
            )
        self._absolute_runs()
        self.timings: dict[str, float] = self.state.setdefault("seconds", {})
        self.started = time.time()

    def _absolute_runs(self) -> None:
        """Stage folders an earlier version recorded relative to its working directory, as the folders they are.

        A stage's folder is always ``<out>/runs/<task>/<stamp>_<stage>``, so a relative entry is its name under this
        ``--out``, wherever the rerun starts (given teachers are recorded absolute and stay).
        """
        for name, path in self.state.get("runs", {}).items():
            if not Path(path).is_absolute():
                self.state["runs"][name] = str(self.out / "runs" / TASK / Path(path).name)

    def _save(self) -> None:
        with self._lock:
            atomic_write(self.state_path, yaml.safe_dump(self.state, sort_keys=False))

    def _common(self) -> list[str]:
        a = self.args
        out = ["--device", a.device, "--seed", str(a.seed), "--no-progress", "--log-root", str(self.out / "runs")]
        return out

    def seconds_left(self) -> float:
        """Of ``--max-seconds`` for this call (infinite without it)."""
        if not self.args.max_seconds:
            return float("inf")
        return self.args.max_seconds - (time.time() - self.started)

    def stage(self, name: str, module: str, args: list[str], budget_flag: str) -> Path:
        """Run or resume one training stage; returns its run folder.

        A new stage's run folder is recorded in ``pipeline.yaml`` before the stage starts (``--run-dir``), so a
        rerun after a signal (or a crash) resumes that folder when it holds a checkpoint, and starts the stage over
        in it when it holds none. A finished stage is recorded as such (``finished``); if its folder is gone later,
        the rerun says so instead of training it again.
        """
        with self._lock:
            runs = self.state.setdefault("runs", {})
            if name in self.state.get("finished", []) and not Path(runs[name]).is_dir():
                raise ValueError(
                    f"{self.state_path} records stage '{name}' at {runs[name]}, which is not there: restore the "
                    f"folder (or remove the stage from {self.state_path.name} to train it again)"
                )
            if name in runs and run_finished(Path(runs[name])):
                print(f"[{name}] done: {runs[name]}")
                return Path(runs[name])
            seconds = min(self.args.max_stage_seconds or float("inf"), self.seconds_left())
            if seconds < 60:
                raise StagePausedError(name)
            limit = [budget_flag, f"{seconds:.0f}"] if seconds < float("inf") else []
            self._check(name)
            resume = name in runs and has_checkpoint(runs[name])
            run = runs.setdefault(name, str(self.out / "runs" / TASK / run_dir_name(name)))
            self._save()  # recorded before it starts; a stage stopped before its first checkpoint starts over in it
        start = time.time()
        if resume:
            code = self._run(module, ["--resume", run, *limit, "--no-progress"], name)
        else:
            code = self._run(module, [*args, *self._common(), "--name", name, "--run-dir", run, *limit], name)
        with self._lock:
            self.timings[name] = self.timings.get(name, 0.0) + time.time() - start
            self._save()
        self._stopped(name, module, code, Path(run))
        if not run_finished(Path(run)):
            raise StagePausedError(name)
        with self._lock:
            if name not in self.state.setdefault("finished", []):  # a finished stage's folder gone: named, not redone
                self.state["finished"].append(name)
                self._save()
        return Path(run)

    def _at_once(self, stages: list[tuple[str, Callable[[], Path]]]) -> dict[str, Path]:
        """Each ``(name, start)``'s run folder, ``--jobs`` of them at a time (in order with ``--jobs 1``).

        Every stage started runs to its end; then the first failure is raised: a signal's stop first (it names
        the stage it stopped), else the first stage's error in the given order.
        """
        if self.args.jobs == 1:
            return {name: start() for name, start in stages}
        with ThreadPoolExecutor(max_workers=self.args.jobs, thread_name_prefix="stage") as pool:
            futures = {name: pool.submit(start) for name, start in stages}
        errors = [f.exception() for f in futures.values() if f.exception() is not None]
        if errors:
            raise next((e for e in errors if isinstance(e, PipelineStopped)), errors[0])
        return {name: f.result() for name, f in futures.items()}

    def _run(self, module: str, args: list[str], stage: str) -> int:
        """``tacbpm-<module> args`` as a child the signals are forwarded to, until it exits; its exit code.

        With ``--jobs`` above 1 its lines are printed with ``[<stage>]`` before them.
        """
        prefix = f"[{stage}] " if self.args.jobs > 1 else None
        print(f"{prefix or ''}$ tacbpm-{module} {' '.join(args)}", flush=True)
        return self.signals.run([sys.executable, "-m", f"tacbpm.cli.{module}", *args], prefix)

    def _check(self, stage: str) -> None:
        """Stop before ``stage`` if a signal came since the last stage.

        Raises:
            PipelineStopped: If one did.
        """
        if self.signals.signum is not None:
            raise PipelineStopped(self.signals.signum, stage, before=True)

    def _stopped(self, stage: str, module: str, code: int, run: Path | None) -> None:
        """Raise if stage's child stopped on a signal (forwarded, or sent to it alone) or failed.

        Raises:
            PipelineStopped: If a signal stopped the child or came while it ran.
            subprocess.CalledProcessError: If it failed.
        """
        signum = self.signals.signum or (
            code - 128 if code in (129, 130, 143) else -code if -code in (1, 2, 15) else None
        )
        if signum is not None:
            saved = run is not None and has_checkpoint(run)
            raise PipelineStopped(signum, stage, saved=saved)
        if code != 0:
            raise subprocess.CalledProcessError(code, f"tacbpm-{module} (stage '{stage}')")

    def given_teachers(self) -> Path:
        """``--teachers``: trained teachers instead of the teachers stage (recorded, and checked once)."""
        from tacbpm.runners.teachers import find_teacher_checkpoints

        path = Path(zoo.resolve(self.args.teachers)).resolve()
        try:
            found = [obj for obj, _ in find_teacher_checkpoints(str(path))]
        except FileNotFoundError as err:
            raise ValueError(f"--teachers {path}: {err}") from None
        wanted = [f"sphere_{s / 10:.1f}" for s in range(3, 11)]
        if found != wanted:
            raise ValueError(f"--teachers {path}: teachers {found}, the pipeline distills {wanted}")
        given = self.state.setdefault("runs", {}).setdefault("teachers", str(path))
        if given != str(path):
            raise ValueError(f"{self.out} distills the teachers in {given}, not {path}")
        self.state["teachers_given"] = True
        self._save()
        print(f"[teachers] given: {path}")
        return path

    def run(self) -> None:
        """Every stage in order; stops at --stop-after or when a stage ran out of its time slice."""
        stop = self.args.stop_after
        if self.state.get("teachers_given") and not self.args.teachers:
            raise ValueError(f"{self.out} distills given teachers: pass --teachers {self.state['runs']['teachers']}")
        teachers = self.given_teachers() if self.args.teachers else self.teachers()
        if stop == "teachers":
            return
        priors = self.priors(teachers)
        if stop == "prior":
            return
        policies = self.downstream(priors["prior"])
        if stop == "downstream":
            return
        self.evaluate(policies)

    def teachers(self) -> Path:
        """The eight sphere teachers in one run (the preset's sizes, or the teachers_spheres preset's)."""
        p = self.p
        teacher_preset = ["--preset", "teachers_spheres"] if p["paper_cfg"] else []
        n, it = p["teacher"] or (None, None)
        sizes = [] if n is None else ["--num-envs", str(n), "--max-iterations", str(it)]
        flags = [*teacher_preset, "--teachers", "spheres", *sizes]
        return self.stage("teachers", "train", flags, "--agent.max-wall-time")

    def priors(self, teachers: Path) -> dict[str, Path]:
        """The tactile and the no-tactile prior bundles distilled from ``teachers``."""
        n, it = self.p["distill"]
        distill_preset = ["--preset", "distill_paper"] if self.p["paper_cfg"] else []
        sizes = ["--teachers", str(teachers), "--num-envs", str(n), "--max-iterations", str(it)]
        stages = [
            (name, self._starter(name, "distill", [*distill_preset, *sizes, *extra], "--distill.max-wall-time"))
            for name, extra in (("prior", []), ("prior_no_tactile", ["--no-tactile"]))
        ]
        return {name: run / "prior.pt" for name, run in self._at_once(stages).items()}

    def _starter(self, name: str, module: str, args: list[str], budget_flag: str) -> Callable[[], Path]:
        return lambda: self.stage(name, module, args, budget_flag)

    def downstream(self, prior: Path) -> dict[str, dict[str, str]]:
        """``main``, ``frozen-decoder`` and ``scratch`` on each downstream object: variant -> object -> checkpoint."""
        n, it = self.p["downstream"]
        downstream_preset = ["--preset", "downstream_paper"] if self.p["paper_cfg"] else []
        stages = []
        for variant in DOWNSTREAM:
            for obj in DOWNSTREAM_OBJECTS:
                flags = ["--object", obj, "--variant", variant, "--num-envs", str(n), "--max-iterations", str(it)]
                flags += [] if variant == "scratch" else ["--prior", str(prior)]
                name = f"{variant}_{obj}"
                start = self._starter(name, "train", [*downstream_preset, *flags], "--agent.max-wall-time")
                stages.append((name, start))
        runs = self._at_once(stages)
        policies: dict[str, dict[str, str]] = {}
        for variant in DOWNSTREAM:
            for obj in DOWNSTREAM_OBJECTS:
                policies.setdefault(variant, {})[obj] = str(latest_checkpoint(runs[f"{variant}_{obj}"]))
        return policies

    def evaluate(self, policies: dict[str, dict[str, str]]) -> None:
        """The transfer table of the downstream policies, once per set of checkpoints."""
        attempts, envs = self.p["eval"]
        start = time.time()
        runs = ",".join(f"{v}=" + "|".join(f"{o}:{c}" for o, c in per.items()) for v, per in policies.items())
        if self.state.get("evaluated") == runs and (self.out / "results" / "transfer.md").is_file():
            print(f"[eval] done: {self.out / 'results' / 'transfer.md'}")
            return
        if self.seconds_left() < 120:
            raise StagePausedError("eval")
        self._check("eval")
        code = self._run(
            "eval",
            [
                "--table",
                "transfer",
                "--runs",
                runs,
                "--objects",
                ",".join(DOWNSTREAM_OBJECTS),
                "--episodes",
                str(attempts),
                "--num-envs",
                str(envs),
                "--device",
                self.args.device,
                "--out",
                str(self.out / "results"),
                "--name",
                "transfer",
                "--overwrite",  # new checkpoints: a new table
            ],
            "eval",
        )
        self._stopped("eval", "eval", code, None)
        self.timings["eval"] = time.time() - start
        self.state["evaluated"] = runs  # these checkpoints: a rerun does not evaluate them again
        self._save()
        print(f"pipeline complete: {self.out / 'results' / 'transfer.md'}")


class StagePausedError(Exception):
    """A stage used its time slice; rerun the pipeline to continue it."""


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-pipeline``."""
    import tacbpm_tasks
    from tacbpm.cli._run import USER_ERRORS, error_line
    from tacbpm.runs import check_writable_dir

    args = tyro.cli(
        PipelineArgs, prog="tacbpm-pipeline", args=sys.argv[1:] if argv is None else argv, description=__doc__
    )
    try:
        tacbpm_tasks.resolve_device(args.device)  # checked before any folder or stage
        check_writable_dir(args.out, "--out")
        with ForwardedSignals() as signals:
            Pipeline(args, signals).run()
    except PipelineStopped as stop:
        print(f"tacbpm-pipeline: {stop.line()}", file=sys.stderr)
        return stop.exit_code
    except RunInterrupted as stop:  # a second signal between stages
        print(f"tacbpm-pipeline: {PipelineStopped(stop.signum, None).line()}", file=sys.stderr)
        return stop.exit_code
    except StagePausedError as stage:
        print(f"stage '{stage}' paused at its time limit; rerun the same command to continue")
    except subprocess.CalledProcessError as err:
        stage = " ".join(err.cmd[2:4]) if isinstance(err.cmd, list) else err.cmd
        print(f"tacbpm-pipeline: error: {stage} stopped with exit {err.returncode} (see above)", file=sys.stderr)
        return 2
    except USER_ERRORS as err:
        print(f"tacbpm-pipeline: error: {error_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tacbpm-pipeline: interrupted; rerun the same command to continue", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
