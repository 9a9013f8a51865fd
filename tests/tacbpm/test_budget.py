"""The run's budget: one type for the CLIs (nothing left to resume), the loop (stop early) and the pipeline."""

import time

from tacbpm.algorithms.distillation import DistillCfg
from tacbpm.runners.budget import Budget


def test_a_budget_says_why_a_run_has_nothing_left_and_when_to_stop_early():
    budget = Budget(max_iterations=3, max_env_steps=1000)
    assert budget.reached(iterations=2, env_steps=999) == ""
    assert budget.reached(iterations=3, env_steps=0) == "3 of 3 iterations"
    assert budget.reached(iterations=1, env_steps=1000) == "1000 of 1000 env steps"
    assert Budget(max_iterations=3).reached(iterations=1, env_steps=10**9) == ""  # 0: no env-step limit
    assert budget.stop_early(env_steps=1000, wall_start=time.time())
    assert not Budget(max_iterations=3, max_wall_time=60.0).stop_early(env_steps=0, wall_start=time.time())
    assert Budget(max_iterations=3, max_wall_time=1.0).stop_early(env_steps=0, wall_start=time.time() - 2.0)


def test_a_budget_reads_a_config_object_and_its_saved_mapping_alike():
    cfg = DistillCfg(max_iterations=7)
    assert Budget.of(cfg) == Budget.of({"max_iterations": 7, "max_env_steps": None}) == Budget(max_iterations=7)
