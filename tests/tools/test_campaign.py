"""The GPU campaign's queue on CPU: a unit runs into its output folder, lands into a repository, and ``next``
moves on only once the landing is committed."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import tools.campaign as c

TINY = "tests/tools/campaign_tiny.yaml"


def campaign(repo_root, root, *args, ok=True, queue=TINY):
    env = {**os.environ, "TACBPM_CAMPAIGN": str(repo_root / queue), "TACBPM_CAMPAIGN_ROOT": str(root)}
    done = subprocess.run(
        [sys.executable, "-m", "tools.campaign", *args], cwd=repo_root, env=env, capture_output=True, text=True
    )
    if ok:
        assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-3000:]
    return done


def git(root, *args):
    return subprocess.run(["git", *args], cwd=root, check=True, capture_output=True, text=True).stdout.strip()


def commit_all(root, message):
    """Commit everything under ``root``: what a landing wrote is then landed (``next`` reads git)."""
    git(root, "add", ".")
    git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", message)


@pytest.fixture
def landing_repo(tmp_path):
    """An empty repository to land into, with one commit (the one the units name)."""
    root = tmp_path / "repo"
    (root / "zoo").mkdir(parents=True)
    (root / "zoo" / "manifest.yaml").write_text("{}\n")
    (root / "README.md").write_text("# x\n\n## Results\n\n" + "\n".join(c.README_MARKERS) + "\n\n## Next\n")
    git(root, "init", "-q")
    commit_all(root, "start")
    return root, git(root, "rev-parse", "--short", "HEAD")


def as_gpu_record(out, commit):
    """The CPU run's record as a GPU call's (land refuses CPU cards: campaign results come from a GPU)."""
    record = json.loads((out / "unit.json").read_text())
    record |= {"card": "NVIDIA H100 80GB HBM3", "commit": commit, "device": "cuda:0"}
    (out / "unit.json").write_text(json.dumps(record))
    return record


def test_teachers_unit_runs_lands_and_next_moves_on(repo_root, landing_repo, tmp_path):
    root, commit = landing_repo
    assert campaign(repo_root, root, "next").stdout.strip() == "ab-tiny"
    shared = tmp_path / "shared" / "campaign"  # laid out as a unit that arrives already run (../shared/campaign/)
    out = shared / "teachers-tiny"
    campaign(repo_root, root, "run", "teachers-tiny", "--out", str(out), "--commit", commit, "--device", "cpu",
             "--work", str(tmp_path / "work"))  # fmt: skip
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted(["unit.json", "log.txt", "rows.json", "curve.csv", "run.tar",
                            "teacher_sphere_0.3.pt", "teacher_sphere_0.7.pt"])  # fmt: skip
    record = json.loads((out / "unit.json").read_text())
    assert record["status"] == "landed" and record["card"] == "CPU" and record["commit"] == commit
    rows = json.loads((out / "rows.json").read_text())
    assert [r["object"] for r in rows] == ["sphere_0.3", "sphere_0.7"]
    assert all(r["env_steps"] == 128 and r["summary"]["attempts"] == 4 and r["substeps"] == 10 for r in rows)

    as_gpu_record(out, commit)  # a CPU card or a commit not of this repository is refused: BREAKS' cases
    campaign(repo_root, root, "land", "teachers-tiny", str(shared))  # the unit's folder is found in it
    manifest = yaml.safe_load((root / "zoo" / "manifest.yaml").read_text())
    entry = manifest["teachers_spheres/teacher_sphere_0.3"]
    assert entry["card"] == "NVIDIA H100 80GB HBM3" and entry["commit"] == commit and entry["env_steps"] == 128
    assert (
        entry["eval"]["attempts"] == 4 and "tacbpm-eval --checkpoint zoo/teachers_spheres/" in entry["eval"]["command"]
    )
    assert (root / "zoo" / "teachers_spheres" / "teacher_sphere_0.7.pt").is_file()
    landed_record = json.loads((root / "results" / "campaign" / "teachers-tiny.json").read_text())
    sizes = sum(p.stat().st_size for p in (root / "zoo" / "teachers_spheres").iterdir())
    sizes += sum(p.stat().st_size for p in (root / "results" / "teachers" / "teachers-tiny").iterdir())
    assert landed_record["landed_bytes"] == sizes  # its own files: not the manifest, tables or ledger it rewrites
    landed = sorted(p.name for p in (root / "results" / "teachers" / "teachers-tiny").iterdir())
    assert landed == ["config.yaml", "curve.csv", "rows.json"]  # no MCAP log: the repo stays small
    table = (root / "results" / "teachers.md").read_text()
    assert "| sphere_0.3 |" in table and "| sphere_0.7 |" in table and "NVIDIA H100 80GB HBM3" in table
    ledger = (root / "results" / "campaign.md").read_text()
    assert "| teachers-tiny | landed | NVIDIA H100 80GB HBM3 |" in ledger and "Queued: ab-tiny" in ledger
    readme = (root / "README.md").read_text()
    assert "| teachers-tiny | sphere_0.3 0.0 %" in readme and readme.endswith("## Next\n")
    # landed only once committed: the queue reads git, not the files
    assert "queued  teachers-tiny" in campaign(repo_root, root, "list").stdout
    commit_all(root, "land teachers-tiny")
    listing = campaign(repo_root, root, "list").stdout
    assert "landed  teachers-tiny" in listing and "queued  ab-tiny" in listing
    assert campaign(repo_root, root, "next").stdout.strip() == "ab-tiny"


# 34 s; the eval kind's table and its landing checks stay in the default suite (fake outputs, test_land_*)
@pytest.mark.slow
def test_eval_unit_evaluates_what_its_input_landed_and_lands_the_table(repo_root, landing_repo, tmp_path, tiny_run):
    root, commit = landing_repo
    out, work = tmp_path / "eval-tiny", str(tmp_path / "work")
    early = campaign(repo_root, root, "run", "eval-tiny", "--out", str(out), "--commit", commit, ok=False)
    assert early.returncode == 2 and "needs ['results/campaign/downstream-tiny.json']" in early.stderr
    # its input lands (made without running it: the session's tiny teacher run stands in for its policy, once it
    # says it is the unit's: a teacher of sphere_0.5 is refused as a block_03 `main` policy)
    import torch

    down = fake_unit_output(tmp_path / "down", "downstream-tiny", commit, policy=tiny_run / "model_1.pt")
    refused = campaign(repo_root, root, "land", "downstream-tiny", str(down), ok=False)
    assert (
        refused.returncode == 2 and "was trained on ['sphere_0.5']; unit 'downstream-tiny' trains on" in refused.stderr
    )
    payload = torch.load(down / "policy.pt", weights_only=False)
    payload["config"]["env"]["scene"]["objects"] = ["block_03"]
    torch.save(payload, down / "policy.pt")
    refused = campaign(repo_root, root, "land", "downstream-tiny", str(down), ok=False)
    assert refused.returncode == 2 and "is of variant None; unit 'downstream-tiny' lands 'main'" in refused.stderr
    payload["config"]["variant"] = "main"
    torch.save(payload, down / "policy.pt")
    campaign(repo_root, root, "land", "downstream-tiny", str(down))
    campaign(repo_root, root, "run", "eval-tiny", "--out", str(out), "--commit", commit, "--device", "cpu",
             "--work", work)  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == ["log.txt", "table.csv", "table.md", "unit.json"]
    record = as_gpu_record(out, commit)
    assert record["status"] == "landed" and record["result"] == {"evaluated": "zoo/downstream/downstream-tiny.pt"}
    assert record["headline"].startswith("Seen Avg. ") and ", Unseen Avg. " in record["headline"]
    assert "zoo/downstream/downstream-tiny.pt" in (out / "log.txt").read_text()  # the landed file, not a copy
    campaign(repo_root, root, "land", "eval-tiny", str(out))
    landed = root / "results" / "campaign" / "eval-tiny"
    assert sorted(p.name for p in landed.iterdir()) == ["table.csv", "table.md"]
    assert "| sphere_0.3 |" in (landed / "table.md").read_text() and "ours Succ." in (landed / "table.md").read_text()
    assert "| eval-tiny | landed | NVIDIA H100 80GB HBM3 |" in (root / "results" / "campaign.md").read_text()


@pytest.mark.slow
def test_prior_and_downstream_units_run_on_the_landed_zoo_and_land(repo_root, landing_repo, tmp_path):
    root, commit = landing_repo

    def run_and_land(unit):
        out = tmp_path / unit
        campaign(repo_root, root, "run", unit, "--out", str(out), "--commit", commit, "--device", "cpu",
                 "--work", str(tmp_path / "work"))  # fmt: skip
        as_gpu_record(out, commit)
        campaign(repo_root, root, "land", unit, str(out))
        return json.loads((out / "unit.json").read_text())

    run_and_land("teachers-tiny")
    prior = run_and_land("prior-tiny")
    assert prior["status"] == "landed" and "Seen Avg." in prior["headline"] and "Unseen Avg." in prior["headline"]
    assert (root / "zoo" / "priors" / "prior-tiny.pt").is_file()
    assert (root / "results" / "campaign" / "prior-tiny" / "table.csv").is_file()
    down = run_and_land("downstream-tiny")
    assert down["status"] == "landed" and down["headline"].startswith("block_03 ")
    manifest = yaml.safe_load((root / "zoo" / "manifest.yaml").read_text())
    assert manifest["downstream/downstream-tiny"]["kind"] == "main"
    entry = manifest["priors/prior-tiny"]
    assert entry["kind"] == "prior" and entry["card"] == "NVIDIA H100 80GB HBM3"
    from tacbpm.eval.policy import checkpoint_config

    assert checkpoint_config(root / "zoo" / "downstream" / "downstream-tiny.pt")["variant"] == "main"
    import torch

    stored = torch.load(root / "zoo" / "downstream" / "downstream-tiny.pt", weights_only=False)
    assert stored["base"]["file"] == "../priors/prior-tiny.pt"  # what it shares with the zoo's prior is not stored
    assert {k.split(".")[0] for k in stored["base"]["keys"]} == {"prior", "normalizer"}
    prior = torch.load(root / "zoo" / "priors" / "prior-tiny.pt", weights_only=False)
    assert prior["state_dict"]["decoder.0.weight"].dtype == torch.int8  # the zoo's prior: packed layers
    prior["meta"]["again"] = True  # another prior landing where the downstream policy's base is: refused
    torch.save(prior, tmp_path / "prior-tiny" / "prior.pt")
    refused = campaign(repo_root, root, "land", "prior-tiny", str(tmp_path / "prior-tiny"), ok=False)
    assert refused.returncode == 2 and "zoo/downstream/downstream-tiny.pt is stored over" in refused.stderr
    evaluated = run_and_land("eval-tiny")  # the landed policy, evaluated again on another layout
    assert evaluated["result"]["evaluated"] == "zoo/downstream/downstream-tiny.pt"
    assert "Seen Avg." in evaluated["headline"] and "Unseen Avg." in evaluated["headline"]


# 88 s (three calls of a real run); a partial landing's state checks stay in the default suite (test_land_refuses_*)
@pytest.mark.slow
def test_a_resumable_unit_lands_each_call_and_resumes_its_run(repo_root, landing_repo, tmp_path):
    """A call that ends before the budget lands its policy and the run's state; the next resumes it, the last lands."""
    root, commit = landing_repo

    def call(k):
        out = tmp_path / f"call{k}"
        campaign(repo_root, root, "run", "teacher-tiny", "--out", str(out), "--commit", commit, "--device", "cpu",
                 "--work", str(tmp_path / f"work{k}"))  # fmt: skip
        return as_gpu_record(out, commit), out

    first, out = call(1)
    assert first["status"] == "partial" and first["result"]["iterations"] == 1 and (out / "state.tar").is_file()
    assert "after 1 of 2 iterations; the next call continues" in first["headline"]
    campaign(repo_root, root, "land", "teacher-tiny", str(out))
    state = root / "results" / "campaign" / "teacher-tiny" / "state.tar"
    assert state.is_file() and (root / "zoo" / "teachers" / "teacher-tiny.pt").is_file()
    assert not (root / "results" / "campaign" / "teacher-tiny.json").exists()  # not landed: next picks it again
    entry = yaml.safe_load((root / "zoo" / "manifest.yaml").read_text())["teachers/teacher-tiny"]
    assert entry["partial"].startswith("1 of 2 iterations")  # the zoo says it is not finished
    commit_all(root, "the first call of teacher-tiny")
    assert "queued  teacher-tiny" in campaign(repo_root, root, "list").stdout
    fresh = json.loads((out / "unit.json").read_text())  # the first call's output again: it did not continue
    refused = campaign(repo_root, root, "land", "teacher-tiny", str(out), ok=False)
    assert refused.returncode == 2 and "not past the 1 of its landed state" in refused.stderr, fresh
    last, out = call(2)
    assert last["status"] == "landed" and last["result"]["iterations"] == 2
    assert last["result"]["env_steps"] == 2 * first["result"]["env_steps"]  # continued, not started again
    assert "resuming" in (out / "log.txt").read_text() and not (out / "state.tar").exists()
    done = campaign(repo_root, root, "land", "teacher-tiny", str(out)).stdout
    assert not state.exists() and "results/campaign/teacher-tiny/state.tar" in done  # removed, and listed
    landed_record = json.loads((root / "results" / "campaign" / "teacher-tiny.json").read_text())
    own = (root / "zoo" / "teachers" / "teacher-tiny.pt").stat().st_size
    own += sum(p.stat().st_size for p in (root / "results" / "campaign" / "teacher-tiny").iterdir())
    assert landed_record["status"] == "landed" and landed_record["landed_bytes"] == own  # the state's removal: not
    assert "partial" not in yaml.safe_load((root / "zoo" / "manifest.yaml").read_text())["teachers/teacher-tiny"]
    assert len(list((root / "results" / "campaign" / "logs").glob("teacher-tiny_*.txt"))) == 2  # one per call
    ledger = (root / "results" / "campaign.md").read_text()
    assert "| teacher-tiny | partial |" in ledger and "| teacher-tiny | landed |" in ledger


def test_units_refuse_what_they_cannot_finish(repo_root, landing_repo, tmp_path):
    root, commit = landing_repo
    out = tmp_path / "out"
    short = campaign(repo_root, root, "run", "teachers-tiny", "--out", str(out), "--commit", commit,
                     "--minutes-left", "0.5", "--device", "cpu", ok=False)  # fmt: skip
    assert short.returncode == 2 and "not started" in short.stderr and not out.exists()
    out.mkdir()
    (out / "stale.txt").write_text("x")
    busy = campaign(repo_root, root, "run", "teachers-tiny", "--out", str(out), "--commit", commit, "--device", "cpu",
                    ok=False)  # fmt: skip
    assert busy.returncode == 2 and "not empty" in busy.stderr
    early = campaign(repo_root, root, "run", "prior-tiny", "--out", str(tmp_path / "o3"), "--commit", commit, ok=False)
    assert early.returncode == 2 and "needs ['zoo/teachers_spheres']" in early.stderr
    unknown = campaign(repo_root, root, "run", "banana", "--out", str(tmp_path / "o2"), "--commit", commit, ok=False)
    assert unknown.returncode == 2 and "no unit 'banana'" in unknown.stderr and "teachers-tiny" in unknown.stderr


def test_substeps_follow_the_landed_ab_rows(repo_root, landing_repo, tmp_path):
    unit = {"substeps": {"from": "substeps6", "base": "recipe", "within_points": 2.0, "then": 6, "otherwise": 10}}
    rows = tmp_path / "rows.jsonl"
    ctx = {"root": tmp_path / "work"}

    def with_rows(recipe, sub6):
        rows.write_text("".join(json.dumps({"variant": v, "summary": {"success": s}}) + "\n"
                                for v, s in (("recipe", recipe), ("substeps6", sub6)) if s is not None))  # fmt: skip
        return c.teacher_substeps(unit, ctx)

    old = c.runners.AB_ROWS  # where teacher_substeps reads them
    c.runners.AB_ROWS = rows
    try:
        assert with_rows(0.953, 0.940) == 6  # 1.3 points below: within 2
        assert with_rows(0.953, 0.920) == 10  # 3.3 points below
        assert with_rows(0.953, None) == 10  # not run yet
    finally:
        c.runners.AB_ROWS = old


def test_the_real_queue_is_well_formed(repo_root, tmp_path):
    spec = c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")
    names = [u["name"] for u in spec["units"]]
    assert names[:3] == ["gpu-smoke", "substeps6", "bench"] and "teachers-06-10" in names
    assert [u["name"] for u in spec["units"] if u.get("gate")] == ["gpu-smoke"]
    teachers = [o for u in spec["units"] if u["kind"] == "teachers" for o in u["objects"]]
    assert sorted(teachers) == sorted(f"sphere_{s / 10:.1f}" for s in range(3, 11))  # each scale once
    from tacbpm_tasks import list_objects

    objects = {o for u in spec["units"] for o in [*u.get("eval_objects", []), *u.get("object", "").split(",")] if o}
    assert objects - {"multi", "spheres"} <= set(list_objects())  # every object a unit names is an asset
    bad = yaml.safe_load((repo_root / "cfg" / "campaign" / "units.yaml").read_text())
    path = tmp_path / "campaign_bad.yaml"
    for change, refusal in ((lambda units: units.append(dict(units[0])), "appear twice"),
                            (lambda units: units[0].update(inputs=["bench"]), "no unit before it"),
                            (lambda units: units.append({**units[-1], "name": "x", "kind": "eval", "inputs": ["bench"],
                                                         "method": "m"}), "one input, a unit of kind")):  # fmt: skip
        units = [dict(u) for u in bad["units"]]
        change(units)
        path.write_text(yaml.safe_dump({**bad, "units": units}))
        with pytest.raises(c.CampaignError, match=refusal):
            c.load_queue(path)


def test_next_fills_the_lease_with_the_first_unit_that_fits_and_never_one_that_waits(repo_root, monkeypatch):
    spec = c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")
    monkeypatch.setattr(c.queue, "landed", lambda u: False)  # nothing landed, whatever this checkout holds
    monkeypatch.setattr(c.queue, "unit_records", lambda spec: {})  # and nothing measured: the YAML's estimates
    assert c.next_unit(spec)["name"] == "gpu-smoke"
    assert c.next_unit(spec, 60)["name"] == "gpu-smoke"
    assert c.next_unit(spec, 3.5) is None  # the smoke gates the queue: no later unit fills a lease before it lands
    monkeypatch.setattr(c.queue, "landed", lambda u: u["kind"] == "smoke")
    assert c.next_unit(spec)["name"] == "substeps6"
    assert c.next_unit(spec, 6.5)["name"] == "bench"  # the lease's tail: a later short unit, not nothing
    assert c.next_unit(spec, 3.5)["name"] == "bench-taxels"
    assert c.next_unit(spec, 2.0) is None
    monkeypatch.setattr(c.queue, "landed", lambda u: u["kind"] in ("smoke", "ab", "bench"))
    monkeypatch.setattr(c.queue, "missing_inputs", lambda u: ["zoo/teachers_spheres"] if u.get("teachers") else [])
    picked = c.next_unit(spec, 60)
    assert picked["name"] == "teachers-03-07"
    # with every teacher landed but the priors missing, a downstream unit (it reads a prior) is never picked
    monkeypatch.setattr(c.queue, "landed", lambda u: u["kind"] in ("smoke", "ab", "bench", "teachers"))
    monkeypatch.setattr(c.queue, "missing_inputs", lambda u: [u["prior"]] if u.get("prior") else [])
    tail = c.next_unit(spec, 6.5)  # the priors need 9 minutes: a downstream unit that reads no prior fits
    assert tail["name"] == "block_03-scratch" and tail["prior"] is None
    assert c.next_unit(spec, 9.0)["kind"] == "prior"


def test_every_unit_reads_only_what_an_earlier_unit_lands_and_fits_a_call(repo_root):
    """The queue's order is its dependency order: no unit waits on a file or a unit that only a later one makes."""
    made, before, teacher_units = set(), set(), set()
    for unit in c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")["units"]:
        assert unit["minutes"] <= 9, f"{unit['name']}: {unit['minutes']} min does not fit one call after staging"
        for key in ("teachers", "prior", "pretrained"):
            if unit.get(key):
                assert unit[key] in made, f"{unit['name']} reads {unit[key]}, which no earlier unit lands"
        if unit.get("teachers") == "zoo/teachers_spheres":  # the folder exists once the first pair has landed
            missing = teacher_units - set(unit.get("inputs", []))
            assert not missing, f"{unit['name']} distils zoo/teachers_spheres without waiting for {sorted(missing)}"
        for name in unit.get("inputs", []):
            assert name in before, f"{unit['name']} reads the unit {name}, which is not earlier in the queue"
        if unit["kind"] == "teachers":
            teacher_units.add(unit["name"])
            made |= {"zoo/teachers_spheres", *(f"zoo/teachers_spheres/teacher_{o}.pt" for o in unit["objects"])}
        if c.UNIT_KINDS[unit["kind"]].zoo_folder:
            made.add(f"zoo/{c.zoo_file(unit)}")
        before.add(unit["name"])


def test_staging_calls_follow_the_bundle_tools_rule(repo_root):
    spec = c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")
    # 9.4 MB (the tree at this writing): parts of 54.7 MB, three calls, kernels and wheels with the 27.4 MB third
    assert [c.staging_calls(spec, mb) for mb in (9.4, 15.0, 18.0, 27.0, 29.0, 40.0)] == [3, 3, 4, 4, 5, 6]
    assert c.staging_calls(spec, 44.0) == 8  # parts of 20.1 MB; the kernels and wheels do not fit beside the last
    assert c.staging_calls(spec, 45.0) is None  # a part under gpu-bundle's 20 MB: nothing can stage


def test_the_queue_lands_within_its_staging_calls(repo_root):
    """Every device call carries the tree: once every unit has landed, the GPU bundle must still stage beside it.

    The estimates are the YAML's ``landed_mb`` (measured at the paper's sizes), scaled by what landed units
    measured; a zoo format that grows, or units added to the queue, fail here before they stall the campaign.
    """
    spec = c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")
    records = c.unit_records(spec)
    assert all(c.landed_mb(spec, u) > 0 for u in spec["units"]), "every kind needs its landed_mb"
    _, end = c.tree_outlook(spec, records)
    calls = c.staging_calls(spec, end)
    assert calls is not None and calls <= spec["staging_calls"], c.tree_line(spec, records)


def test_estimates_follow_the_minutes_landed_units_of_their_kind_measured(repo_root, landing_repo, tmp_path):
    root, commit = landing_repo
    queue = tmp_path / "queue.yaml"
    queue.write_text(yaml.safe_dump({"call_seconds": 570, "units": [
        {"name": "b1", "kind": "bench", "minutes": 4.0, "what": "a bench", "worlds": [8]},
        {"name": "b2", "kind": "bench", "minutes": 2.0, "what": "another", "worlds": [8]},
        {"name": "b3", "kind": "bench", "minutes": 3.0, "what": "a third", "worlds": [8]},
        {"name": "p1", "kind": "prior", "minutes": 3.0, "what": "a prior", "teachers": "zoo"},
    ]}))  # fmt: skip
    spec = c.load_queue(queue)
    assert c.estimates(spec, {}) == {"b1": 4.0, "b2": 2.0, "b3": 3.0, "p1": 3.0}  # nothing landed: the YAML's
    records = {"b1": {"gpu_minutes": 2.0}, "b2": {"gpu_minutes": 2.0}}  # ratios 0.5 and 1.0: mean 0.75
    assert c.estimates(spec, records) == {"b1": 3.0, "b2": 1.5, "b3": 2.25, "p1": 3.0}  # no prior landed: as is

    def record(name, minutes):
        path = root / "results" / "campaign" / f"{name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"unit": name, "kind": "bench", "status": "landed", "card": "NVIDIA H100 80GB HBM3",
                                    "commit": commit, "gpu_minutes": minutes, "headline": "x", "command": "x",
                                    "started": "2025-01-01T00:00:00+00:00", "result": {}}))  # fmt: skip

    record("b1", 2.0)  # measured half its estimate: b3 is then a 1.5-minute unit
    commit_all(root, "land b1")
    assert campaign(repo_root, root, "next", "--minutes-left", "1.6", queue=queue).stdout.strip() == "b2"  # 1.0
    record("b2", 2.0)
    commit_all(root, "land b2")
    assert campaign(repo_root, root, "next", "--minutes-left", "2.3", queue=queue).stdout.strip() == "b3"  # 2.25
    assert campaign(repo_root, root, "next", "--minutes-left", "2.2", queue=queue, ok=False).returncode == 1  # p1: 3
    listing = campaign(repo_root, root, "list", queue=queue).stdout.splitlines()
    assert listing[0].split()[:6] == ["landed", "b1", "4.0", "min", "est", "2.0"] and "measured" in listing[0]
    assert listing[2].split()[:6] == ["queued", "b3", "3.0", "min", "est", "~2.2"] and "scaled" in listing[2]
    assert listing[3].split()[:6] == ["queued", "p1", "3.0", "min", "est", "a"]  # a prior: none measured yet
    refused = campaign(repo_root, root, "run", "b3", "--out", str(tmp_path / "o"), "--commit", commit,
                       "--minutes-left", "2.2", "--device", "cpu", queue=queue, ok=False)  # fmt: skip
    assert refused.returncode == 2 and "needs about 2.2 GPU minutes" in refused.stderr  # run refuses as next does


def test_baseline_units_pass_their_one_teacher_and_their_pretrained_actor(repo_root, monkeypatch, tmp_path):
    units = {u["name"]: u for u in c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")["units"]}
    commands = []

    def stop(cmd, log, timeout=None):
        commands.append(cmd)
        raise c.CampaignError("stopped after the command")

    monkeypatch.setattr(c.runners, "sh", stop)
    ctx = {"device": "cpu", "work": tmp_path, "log": tmp_path / "log.txt", "deadline": c.Deadline(570)}
    for name, run in (("prior-single-scale", c.run_prior), ("block_03-pretrained-actor", c.run_policy),
                      ("prior-taxels", c.run_prior), ("grasp-teacher", c.run_policy)):  # fmt: skip
        with pytest.raises(c.CampaignError, match="stopped"):
            run(units[name], tmp_path, ctx)
    single, pretrained, taxels, teacher = commands
    assert single[single.index("--only") + 1] == "sphere_1.0" and "--no-tactile" not in single
    assert pretrained[pretrained.index("--variant") + 1] == "pretrained-actor" and "--prior" not in pretrained
    assert pretrained[pretrained.index("--pretrained") + 1].endswith("zoo/teachers_spheres/teacher_sphere_1.0.pt")
    assert taxels[taxels.index("--model.tactile") + 1] == "taxels"
    assert "--variant" not in teacher and teacher[teacher.index("--preset") + 1] == "grasp_teacher"
    for cmd in commands:  # each run goes where the tool says, and is read there (no --log-root to search)
        run_dir = Path(cmd[cmd.index("--run-dir") + 1])
        assert run_dir.parent == tmp_path / "runs" and "--log-root" not in cmd


# ------------------------------------------------------------------------- landing: checked before written

SUMMARY = {"attempts": 4, "success": 0.5, "success_ci": 0.1, "success_wilson_low": 0.2, "success_wilson_high": 0.8,
           "steps": 10.0, "drop": 0.0}  # fmt: skip


ROBUSTNESS_CSV = (
    "perturbation,level,unit,attempts,success,success_ci,success_wilson_low,success_wilson_high,steps,drop\n"
    "nominal,0,,2,1.0,0.0,0.34,1.0,12.0,0.0\n"
    "obs_delay,1,steps,2,0.5,0.69,0.09,0.91,30.0,0.5\n"
)


def fake_unit_output(out, unit, commit, *, status="landed", policy=None):
    """What a GPU call of ``unit`` (teachers-tiny, ab-tiny, prior-tiny, or downstream-tiny with ``policy`` as its
    policy) brings back, made without running it."""
    import shutil
    import tarfile

    import torch

    out.mkdir(parents=True)
    kind = unit.split("-")[0]
    record = {"unit": unit, "kind": kind, "commit": commit, "card": "NVIDIA H100 80GB HBM3", "device": "cuda:0",
              "started": "2025-01-01T00:00:00+00:00", "command": f"python -m tools.campaign run {unit}",
              "status": status, "headline": "a fake result", "result": {"env_steps": 4},
              "gpu_minutes": 1.5}  # fmt: skip
    (out / "unit.json").write_text(json.dumps(record))
    (out / "log.txt").write_text("+ the commands\n")
    if status != "landed":
        return out
    (out / "config.yaml").write_text("command: x\n")
    with tarfile.open(out / "run.tar", "w") as tar:
        tar.add(out / "config.yaml", arcname="config.yaml")
    (out / "config.yaml").unlink()
    (out / "curve.csv").write_text(",".join(c.CURVE_FIELDS) + "\n")
    if kind == "teachers":
        rows = [{"object": o, "env_steps": 128, "iteration": 0, "train_min": 0.1, "summary": SUMMARY, "substeps": 10}
                for o in ("sphere_0.3", "sphere_0.7")]  # fmt: skip
        (out / "rows.json").write_text(json.dumps(rows))
        for r in rows:
            torch.save({"kind": "ppo", "teacher": r["object"], "actor_state_dict": {"mlp.0.weight": torch.zeros(2, 2)}},
                       out / f"teacher_{r['object']}.pt")  # fmt: skip
    elif kind == "bench":
        (out / "curve.csv").unlink()
        row = {"worlds": 4, "variant": "base", "physics_steps_per_s": 900.0, "env_steps_per_s": 800.0}
        (out / "bench.json").write_text(json.dumps({"device": "NVIDIA H100 80GB HBM3", "rows": [row]}))
    elif kind == "smoke":
        (out / "curve.csv").unlink()
        stage = {"stage": "pipeline", "what": "x", "exit": 0, "seconds": 3.0, "ok": True, "problem": None,
                 "last_line": "pipeline complete", "figures": {}}  # fmt: skip
        (out / "smoke.json").write_text(
            json.dumps({"card": "NVIDIA H100 80GB HBM3", "passed": True, "stages": [stage]})
        )
        (out / "smoke.md").write_text("| stage |\n")
    elif kind == "robustness":
        (out / "curve.csv").unlink()
        (out / "robustness.md").write_text("| perturbation |\n")
        (out / "robustness.csv").write_text(ROBUSTNESS_CSV)
        (out / "robustness.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    elif kind == "ab":
        card = "NVIDIA H100 80GB HBM3"
        row = {"variant": "substeps6", "commit": commit, "card": card, "eval_card": card, "env_steps": 256,
               "train_seconds": 6.0, "overrides": {}, "summary": SUMMARY}  # fmt: skip
        (out / "row.json").write_text(json.dumps(row))
    else:
        (out / "curve.csv").unlink()
        if kind == "prior":
            meta = {"iteration": 0, "env_steps": 4, "config": {"task": "InHandAnyPose"}}
            torch.save({"format": "tacbpm.prior_bundle/1", "meta": meta}, out / "prior.pt")
        else:
            shutil.copy(policy, out / "policy.pt")
        (out / "table.md").write_text("| method | x |\n")
        (out / "table.csv").write_text("method,x\n")
    return out


def snapshot(root):
    """Every path under ``root`` but .git, with each file's SHA-256: what a refused landing must leave alone."""
    import hashlib

    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(root.rglob("*"))
        if ".git" not in p.relative_to(root).parts
    }


def set_record(out, **fields):
    record = json.loads((out / "unit.json").read_text())
    (out / "unit.json").write_text(json.dumps(record | fields))


def truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def without(path, key):
    path.write_text(json.dumps({k: v for k, v in json.loads(path.read_text()).items() if k != key}))


def damage(case, out, root):
    """Break a unit's output folder (or the repo it lands in) as ``case`` says."""
    if case == "a teacher file missing":
        (out / "teacher_sphere_0.7.pt").unlink()
    elif case == "a truncated teacher":
        truncate(out / "teacher_sphere_0.3.pt")
    elif case == "rows.json not JSON":
        (out / "rows.json").write_text("[{")
    elif case == "a row without its summary":
        (out / "rows.json").write_text(json.dumps([{"object": "sphere_0.3"}, {"object": "sphere_0.7"}]))
    elif case == "a teacher missing from rows.json":
        (out / "rows.json").write_text(json.dumps(json.loads((out / "rows.json").read_text())[:1]))
    elif case == "run.tar not a tar":
        (out / "run.tar").write_bytes(b"x" * 700)
    elif case == "commit HEAD":
        set_record(out, commit="HEAD")
    elif case == "commit a branch":
        git(root, "branch", "trunk")
        set_record(out, commit="trunk")
    elif case == "commit a branch named like a hash":
        git(root, "branch", "deadbee")
        set_record(out, commit="deadbee")
    elif case == "commit a tree":
        set_record(out, commit=git(root, "rev-parse", "HEAD^{tree}"))
    elif case == "card CPU":
        set_record(out, card="CPU")
    elif case == "unit.json not JSON":
        (out / "unit.json").write_text("{")
    elif case == "unit.json without its commit":
        without(out / "unit.json", "commit")
    elif case == "a malformed manifest":
        (root / "zoo" / "manifest.yaml").write_text("a: [\n")
    elif case == "an ab row missing":
        (out / "row.json").unlink()
    elif case == "a truncated prior":
        truncate(out / "prior.pt")
    elif case == "a prior's table missing":
        (out / "table.csv").unlink()
    elif case.startswith("gpu_minutes"):
        value = {"NaN": "NaN", "Infinity": "Infinity", "negative": "-30"}[case.split()[1]]
        text = (out / "unit.json").read_text()
        (out / "unit.json").write_text(text.replace('"gpu_minutes": 1.5', f'"gpu_minutes": {value}'))
    elif case == "teachers swapped":
        a, b = out / "teacher_sphere_0.3.pt", out / "teacher_sphere_0.7.pt"
        data = a.read_bytes()
        a.write_bytes(b.read_bytes())
        b.write_bytes(data)
    elif case == "a bench rate of 0":
        (out / "bench.json").write_text((out / "bench.json").read_text().replace("800.0", "0.0"))
    elif case == "a made-up card":
        set_record(out, card="NVIDIA fake")
    elif case == "a card with trailing spaces":
        set_record(out, card="NVIDIA H100 80GB HBM3  ")
    elif case == "device cpu":
        set_record(out, device="cpu")
    elif case == "a success over 1":
        rows = json.loads((out / "rows.json").read_text())
        rows[1]["summary"]["success"] = 1.5
        (out / "rows.json").write_text(json.dumps(rows))
    elif case == "a NaN in a row":
        (out / "row.json").write_text(
            (out / "row.json").read_text().replace('"train_seconds": 6.0', '"train_seconds": NaN')
        )
    elif case.startswith("a smoke"):
        data = json.loads((out / "smoke.json").read_text())
        if case == "a smoke stage that failed":
            data["stages"][0] |= {"exit": 1, "ok": False}
        else:
            data["card"] = "NVIDIA H200"
        (out / "smoke.json").write_text(json.dumps(data))
    else:
        raise AssertionError(case)


BREAKS = {  # case: (the unit, what the one-line refusal names)
    "a teacher file missing": ("teachers-tiny", "teacher_sphere_0.7.pt: missing"),
    "a truncated teacher": ("teachers-tiny", "teacher_sphere_0.3.pt is not a readable checkpoint"),
    "rows.json not JSON": ("teachers-tiny", "rows.json"),
    "a row without its summary": ("teachers-tiny", "rows.json"),
    "a teacher missing from rows.json": ("teachers-tiny", "sphere_0.7"),
    "run.tar not a tar": ("teachers-tiny", "run.tar"),
    "commit HEAD": ("teachers-tiny", "'HEAD'"),
    "commit a branch": ("teachers-tiny", "'trunk'"),
    "commit a branch named like a hash": ("teachers-tiny", "'deadbee' is not a commit in this repository"),
    "commit a tree": ("teachers-tiny", "not a commit in this repository"),
    "card CPU": ("teachers-tiny", "'CPU'"),
    "unit.json not JSON": ("teachers-tiny", "unit.json"),
    "unit.json without its commit": ("teachers-tiny", "commit"),
    "a malformed manifest": ("teachers-tiny", "manifest.yaml"),
    "an ab row missing": ("ab-tiny", "row.json: missing"),
    "a truncated prior": ("prior-tiny", "prior.pt"),
    "a prior's table missing": ("prior-tiny", "table.csv: missing"),
    "a smoke stage that failed": ("smoke-tiny", "stages ['pipeline'] did not pass"),
    "gpu_minutes NaN": ("teachers-tiny", "NaN where a finite number belongs"),
    "a bench rate of 0": ("bench-tiny", "has ['env_steps_per_s'] not > 0"),
    "teachers swapped": ("teachers-tiny", "of teacher 'sphere_0.7', not the PPO teacher of sphere_0.3"),
    "gpu_minutes Infinity": ("teachers-tiny", "Infinity where a finite number belongs"),
    "gpu_minutes negative": ("teachers-tiny", "gpu_minutes = -30"),
    "a made-up card": ("teachers-tiny", "'NVIDIA fake' is not an NVIDIA GPU's name"),
    "a card with trailing spaces": ("teachers-tiny", "'NVIDIA H100 80GB HBM3  '"),
    "device cpu": ("teachers-tiny", "device 'cpu', not a CUDA device"),
    "a success over 1": ("teachers-tiny", "success = 1.5, outside [0, 1]"),
    "a NaN in a row": ("ab-tiny", "row.json: NaN where a finite number belongs"),
    "a smoke run on another card": ("smoke-tiny", "ran on 'NVIDIA H200'"),
}


@pytest.mark.parametrize("case", sorted(BREAKS))
def test_land_refuses_a_broken_unit_in_one_line_and_changes_nothing(repo_root, landing_repo, tmp_path, case):
    root, commit = landing_repo
    unit, named = BREAKS[case]
    out = fake_unit_output(tmp_path / "out", unit, commit)
    damage(case, out, root)
    before = snapshot(root)
    refused = campaign(repo_root, root, "land", unit, str(out), ok=False)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    said = refused.stderr
    assert said.startswith("python -m tools.campaign: error: ") and said.count("\n") == 1, said
    assert named in refused.stderr
    assert snapshot(root) == before


@pytest.mark.parametrize(("unit", "status"), [("teachers-tiny", "landed"), ("ab-tiny", "landed"),
                                              ("prior-tiny", "landed"), ("teachers-tiny", "failed"),
                                              ("smoke-tiny", "landed"), ("bench-tiny", "landed")])  # fmt: skip
def test_land_lists_every_path_it_touched(repo_root, landing_repo, tmp_path, unit, status):
    root, commit = landing_repo
    out = fake_unit_output(tmp_path / "out", unit, commit, status=status)
    done = campaign(repo_root, root, "land", unit, str(out))
    listed = done.stdout.split("commit these:", 1)[1].split()
    changed = git(root, "status", "--porcelain", "--untracked-files=all").splitlines()
    assert sorted(listed) == sorted(line.split(maxsplit=1)[1] for line in changed)
    assert {"results/campaign/attempts.jsonl", "results/campaign.md", "README.md",
            f"results/campaign/logs/{unit}_{commit}.txt"} <= set(listed)  # fmt: skip
    if status == "landed":
        assert f"results/campaign/{unit}.json" in listed


def test_land_writes_the_attempt_last(repo_root, landing_repo, tmp_path):
    """A landing stopped before its end leaves no attempt: the ledger never shows a unit without its result."""
    root, commit = landing_repo
    out = fake_unit_output(tmp_path / "out", "teachers-tiny", commit)
    (root / "results" / "campaign.md").mkdir(parents=True)  # the ledger cannot be written
    stopped = campaign(repo_root, root, "land", "teachers-tiny", str(out), ok=False)
    assert stopped.returncode == 2 and stopped.stderr.startswith("python -m tools.campaign: error: "), stopped.stderr
    assert "Traceback" not in stopped.stderr and "campaign.md" in stopped.stderr
    assert not (root / "results" / "campaign" / "attempts.jsonl").exists()


def test_landed_teachers_have_their_sha256_in_the_manifest(repo_root, landing_repo, tmp_path):
    import hashlib

    root, commit = landing_repo
    out = fake_unit_output(tmp_path / "out", "teachers-tiny", commit)
    campaign(repo_root, root, "land", "teachers-tiny", str(out))
    manifest = yaml.safe_load((root / "zoo" / "manifest.yaml").read_text())
    for obj in ("sphere_0.3", "sphere_0.7"):
        entry = manifest[f"teachers_spheres/teacher_{obj}"]
        assert entry["sha256"] == hashlib.sha256((out / f"teacher_{obj}.pt").read_bytes()).hexdigest()


def test_the_paper_tables_merge_the_landed_units_tables(monkeypatch, tmp_path):
    """Table II's rows come from three units per method: the Unseen Avg. spans two of them, marks say met or not."""
    from tacbpm.eval.tables import generalist_table

    monkeypatch.setattr(c.ledger, "RECORDS", tmp_path)

    def s(x):
        return {"success": x, "success_ci": 0.01, "steps": 30.0, "steps_ci": 1.0}

    cells = {"t2-ours-seen": ("ours", {"sphere_0.3": s(0.95), "sphere_0.4": s(0.93)}),
             "t2-ours-unseen": ("ours", {"sphere_1.1": s(0.7)}),
             "t2-ours-shapes": ("ours", {"block_01": s(0.4)}),
             "t2-scratch-seen": ("scratch", {"sphere_0.3": s(0.5)})}  # fmt: skip
    for name, (method, per) in cells.items():
        (tmp_path / name).mkdir()
        seen = [o for o in per if o.startswith("sphere_0")]
        unseen = [o for o in per if o not in seen]
        (tmp_path / name / "table.csv").write_text(generalist_table({method: per}, seen, unseen)[1])
    marks = {"ours": {"Seen Avg.": 0.9, "Unseen Avg.": 0.6}, "scratch": {"sphere_1.1": 0.1}}
    table = {"name": "Table II", "what": "x", "layout": "sphere-generalist", "units": ["t2-*"], "marks": marks}
    units = [{"name": n, "kind": "eval", "eval_objects": list(per)} for n, (_, per) in cells.items()]
    spec = {"units": [*units, {"name": "t2-scratch-unseen", "kind": "eval"}], "tables": [table]}
    records = {n: {"card": "NVIDIA H100 80GB HBM3", "commit": "abc1234"} for n in cells if n != "t2-scratch-seen"}
    text = c.tables_text(spec, records)  # t2-scratch-seen's table is there but it has not landed: left out
    unseen = next(line for line in text.splitlines() if line.startswith("| **Unseen Avg.**"))
    assert "55.00±" in unseen  # the mean of sphere_1.1 (70 %) and block_01 (40 %), two units' rows
    assert "| sphere_1.1 |" in text and "| block_01 |" in text and "scratch" not in text.split("From 3 of 5")[0]
    assert "ours Seen Avg.: 94.0 % against the paper's 95.6 %" not in text  # the table's own marks, not the paper's
    assert "- ours Seen Avg.: 94.0 % against the paper's 90.0 %: met" in text
    assert "- ours Unseen Avg.: 55.0 % against the paper's 60.0 %: NOT met" in text
    assert "- scratch sphere_1.1: the paper's 10.0 %; not landed yet" in text
    assert "Not landed yet: t2-scratch-seen, t2-scratch-unseen." in text
    assert "t2-ours-unseen (NVIDIA H100 80GB HBM3, abc1234)" in text
    records.pop("t2-ours-shapes")  # until the shapes land, the Unseen Avg. is only so far: no verdict
    assert "- ours Unseen Avg.: 70.0 % over 1 of its 2 rows so far (the paper's 60.0 %)" in c.tables_text(spec, records)
    records["t2-ours-shapes"] = {"card": "NVIDIA H100 80GB HBM3", "commit": "abc1234"}
    records["t2-scratch-seen"] = {
        "card": "NVIDIA H100 80GB HBM3",
        "commit": "abc1234",
    }  # landing now: its table pending
    (tmp_path / "t2-scratch-seen" / "table.csv").unlink()
    pending = {tmp_path / "t2-scratch-seen" / "table.csv": generalist_table({"scratch": cells["t2-scratch-seen"][1]},
                                                                           ["sphere_0.3"], [])[1].encode()}  # fmt: skip
    assert "scratch Succ." in c.tables_text(spec, records, pending)


def test_the_queues_tables_name_units_of_their_layout(repo_root):
    from fnmatch import fnmatch

    spec = c.load_queue(repo_root / "cfg" / "campaign" / "units.yaml")
    assert [t["name"] for t in spec["tables"]] == ["Table II", "Table III", "Table IV", "Table V"]
    for table in spec["tables"]:
        units = [u for u in spec["units"] if any(fnmatch(u["name"], p) for p in table["units"])]
        assert units, table["name"]
        assert {u.get("table") for u in units} == {table["layout"]}, table["name"]
        column = {u["name"]: u.get("label") or u.get("method") or u.get("variant") or u["kind"] for u in units}
        cells = [(column[u["name"]], o) for u in units for o in u.get("eval_objects", [u.get("object")])]
        assert len(cells) == len(set(cells)), table["name"]  # no (method, object) cell from two units
        for u in units:  # an eval unit's column is its policy's: one policy, one column
            if u["kind"] == "eval" and u["inputs"][0] in column:
                assert column[u["name"]] == column[u["inputs"][0]], (table["name"], u["name"])
    assert (repo_root / "results" / "tables.md").read_text() == c.tables_text(spec, c.unit_records(spec))  # current


def test_the_smoke_unit_lands_only_when_every_stage_passed_and_holds_the_queue_till_then(
    repo_root, landing_repo, tmp_path, monkeypatch
):
    """A failed stage makes the attempt ``failed`` (recorded, not landed: ``next`` names it and stays on it); a
    run where every stage passed lands its table and opens the queue. The call's timing lands with the attempt."""
    import argparse

    root, commit = landing_repo
    monkeypatch.setenv("TACBPM_CAMPAIGN", str(repo_root / TINY))
    from tools import gpu_smoke as smoke

    def stage(name, code):
        return smoke.Stage(name=name, what=name, timeout=30, command=lambda ctx: [sys.executable, "-c", code])

    def call(name, stages):
        monkeypatch.setattr(smoke, "STAGES", stages)
        out = tmp_path / name
        args = argparse.Namespace(
            unit="smoke-tiny",
            out=str(out),
            commit=commit,
            minutes_left=None,
            seconds=0.0,
            device="cpu",
            work=str(tmp_path / f"work-{name}"),
            call_start=time.time() - 40,
        )
        code = c.run(args)
        record = as_gpu_record(out, commit)
        data = json.loads((out / "smoke.json").read_text())
        (out / "smoke.json").write_text(json.dumps(data | {"card": record["card"]}))
        return code, record, out

    code, record, out = call("failed", [stage("ok", "print('fine')"), stage("broken", "raise SystemExit(3)")])
    assert code == 1 and record["status"] == "failed" and "broken: exited 3" in record["headline"]
    assert record["first_step_s"] is None and 40 <= record["unit_start_s"] < 60 and record["compiled_modules"] == []
    assert "| broken | broken | 3 |" in (out / "log.txt").read_text()  # the stage table is in the call's log
    campaign(repo_root, root, "land", "smoke-tiny", str(out))
    commit_all(root, "the failed attempt")
    assert not (root / "results" / "campaign" / "smoke-tiny.json").exists()
    said = campaign(repo_root, root, "next", ok=False)
    assert "smoke-tiny gates the queue" in said.stderr and "broken: exited 3" in said.stderr
    attempt = json.loads((root / "results" / "campaign" / "attempts.jsonl").read_text().splitlines()[-1])
    assert attempt["status"] == "failed" and attempt["unit_start_s"] == record["unit_start_s"]

    code, record, out = call("passed", [stage("ok", "print('fine')"), stage("also", "print('fine too')")])
    assert code == 0 and record["status"] == "landed" and record["headline"].startswith("2 of 2 stages passed")
    campaign(repo_root, root, "land", "smoke-tiny", str(out))
    assert "| also | also | 0 |" in (root / "results" / "campaign" / "smoke-tiny" / "smoke.md").read_text()
    ledger = (root / "results" / "campaign.md").read_text()
    assert "| smoke-tiny | failed | NVIDIA H100 80GB HBM3 |" in ledger and "| smoke-tiny | landed |" in ledger


def test_the_modules_a_call_compiled_land_with_its_attempt_and_merge_into_the_kernel_archive(
    repo_root, landing_repo, tmp_path
):
    """Even a failed smoke brings its compiled modules: the next lease's cache holds them."""
    from test_cuda_kernels import fake_module

    from tools import cuda_kernels as ck

    root, commit = landing_repo
    for i, names in enumerate((["a", "b"], ["b", "c"])):
        out = fake_unit_output(tmp_path / f"out{i}", "smoke-tiny", commit, status="failed")
        cache = tmp_path / f"cache{i}"
        for name in names:
            fake_module(cache, name)
        assert ck.harvest(cache, 0.0, out / c.KERNELS) == 2
        done = campaign(repo_root, root, "land", "smoke-tiny", str(out))
        assert "results/campaign/kernels/sm90.tar.xz" in done.stdout.split("commit these:", 1)[1].split()
        commit_all(root, f"attempt {i}")
    arch, modules = ck.read_archive((root / "results" / "campaign" / "kernels" / "sm90.tar.xz").read_bytes(), "x")
    assert arch == "sm90" and sorted(modules) == ["wp_a_abc1234", "wp_b_abc1234", "wp_c_abc1234"]
    out = fake_unit_output(tmp_path / "bad", "smoke-tiny", commit, status="failed")
    (out / c.KERNELS).write_bytes(b"garbage")
    refused = campaign(repo_root, root, "land", "smoke-tiny", str(out), ok=False)
    assert refused.returncode == 2 and "not a readable tar.xz" in refused.stderr
    assert git(root, "status", "--porcelain") == ""  # nothing written


def test_a_robustness_unit_lands_its_table_csv_and_plot_and_refuses_a_rate_out_of_range(
    repo_root, landing_repo, tmp_path, monkeypatch
):
    root, commit = landing_repo
    out = fake_unit_output(tmp_path / "out", "robustness-tiny", commit)
    done = campaign(repo_root, root, "land", "robustness-tiny", str(out))
    listed = done.stdout.split("commit these:", 1)[1].split()
    assert {f"results/campaign/robustness-tiny/robustness.{x}" for x in ("md", "csv", "png")} <= set(listed)
    for i, (damage, refusal) in enumerate((
        (lambda o: (o / "robustness.csv").write_text(ROBUSTNESS_CSV.replace("0.5,0.69", "1.5,0.69")),
         "obs_delay 1: success '1.5' is not a rate in [0, 1]"),
        (lambda o: (o / "robustness.csv").write_text(ROBUSTNESS_CSV.replace("nominal", "none")), "no nominal cell"),
        (lambda o: (o / "robustness.png").write_bytes(b"GIF89a"), "not a PNG image"),
    )):  # fmt: skip
        bad = fake_unit_output(tmp_path / f"bad{i}", "robustness-tiny", commit)
        damage(bad)
        refused = campaign(repo_root, root, "land", "robustness-tiny", str(bad), ok=False)
        assert refused.returncode == 2 and refusal in refused.stderr, refused.stderr
    # the run: tacbpm-eval --robustness on the input's zoo file, the headline from its CSV
    calls = []

    def fake_sh(cmd, log, timeout=None):
        calls.append(cmd)
        (tmp_path / "run" / "robustness.csv").write_text(ROBUSTNESS_CSV)

    (tmp_path / "run").mkdir()
    monkeypatch.setattr(c.runners, "sh", fake_sh)
    spec = c.load_queue(repo_root / TINY)
    unit = c.get_unit(spec, "robustness-tiny")
    ctx = {"spec": spec, "device": "cuda:0", "log": tmp_path / "log.txt", "deadline": c.Deadline(600)}
    got = c.run_robustness(unit, tmp_path / "run", ctx)
    assert got["headline"] == "100.0 % nominal; worst obs_delay 1 steps: 50.0 % (2 attempts a cell)"
    (cmd,) = calls
    assert cmd[cmd.index("--checkpoint") + 1].endswith("zoo/downstream/downstream-tiny.pt")
    assert cmd[cmd.index("--perturbations") + 1] == "obs_delay" and "--robustness" in cmd
