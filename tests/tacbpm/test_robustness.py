"""``tacbpm-eval --robustness``: every perturbation at every level is a valid env config, the nominal cell is the
plain evaluation, and the table, the CSV and the plot are written."""

import csv
import io

import pytest

import tacbpm_tasks
from tacbpm.cli import eval as eval_cli
from tacbpm.eval import robustness


def test_every_cell_is_a_valid_config_that_differs_from_the_nominal_one():
    from tacbpm_tasks.config import TaxelCfg

    for name, level in robustness.cells(robustness.pick(None, taxels=True)):
        cfg = tacbpm_tasks.evaluation_setting(tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",)))
        cfg.tactile.taxels = TaxelCfg()
        before = repr(cfg)
        adjust = robustness.adjust(name, level)
        assert (adjust is None) == (name == "nominal")
        if adjust is not None:
            adjust(cfg)
            cfg.validate()
            assert repr(cfg) != before, (name, level)
    assert robustness.pick("push,obs_delay") == ["obs_delay", "push"]
    assert "dead_taxels" not in robustness.pick(None) and "dead_taxels" in robustness.pick(None, taxels=True)
    with pytest.raises(ValueError, match=r"\['taxel_lag'\] are the taxel grids' faults; this policy reads no grids"):
        robustness.pick("taxel_lag")
    with pytest.raises(ValueError, match=r"unknown perturbations \['lag'\]; known: obs_delay"):
        robustness.pick("lag")


def test_the_nominal_cell_is_the_plain_evaluation_and_every_file_is_written(tmp_path, capsys):
    out = tmp_path / "res"
    common = ["--checkpoint", "zoo:teacher_sphere_0.5", "--objects", "sphere_0.5", "--episodes", "4"]
    common += ["--num-envs", "4", "--out", str(out)]
    assert eval_cli.main([*common, "--name", "plain"]) == 0
    assert eval_cli.main([*common, "--robustness", "--perturbations", "action_delay", "--name", "rob"]) == 0
    plain = next(csv.DictReader(io.StringIO((out / "plain.csv").read_text())))
    cells = list(csv.DictReader(io.StringIO((out / "rob.csv").read_text())))
    assert [(c["perturbation"], c["level"]) for c in cells] == [
        ("nominal", "0"),
        *[("action_delay", f"{v:g}") for v in robustness.PERTURBATIONS["action_delay"].levels],
    ]
    assert float(cells[0]["success"]) == pytest.approx(float(plain["success"]))
    assert float(cells[0]["steps"]) == pytest.approx(float(plain["steps"]))
    assert any(float(c["steps"]) != float(cells[0]["steps"]) for c in cells[1:])  # the delay changed the episodes
    assert (out / "rob.png").stat().st_size > 10_000 and "| action_delay | 3 steps |" in (out / "rob.md").read_text()
    capsys.readouterr()
    assert eval_cli.main([*common, "--robustness", "--objects", "sphere_0.5,sphere_0.6"]) == 2
    assert "--robustness evaluates one --checkpoint on one --objects row" in capsys.readouterr().err
