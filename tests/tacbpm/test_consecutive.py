"""The consecutive-goals protocol (OpenAI, DexPBT; Isaac Lab's any-goal rate) beside the paper's per-attempt rate.

The counting is checked on a scripted environment (goal reached, goal timed out, drop, cap, more episodes
than worlds); the zoo teacher must reach goals in a row on CPU.
"""

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tacbpm.eval.protocol import GoalRuns, evaluate_consecutive
from tacbpm.eval.tables import consecutive_table


class ScriptedEnv:
    """World ``w`` plays ``scripts[w]``: per step 's' (the goal is reached), 'd' (the object drops), '.' (neither).

    The script restarts at every episode the protocol or a drop begins; ``resets`` counts the protocol's resets.
    """

    def __init__(self, scripts):
        self.scripts, self.num_envs, self.device = scripts, len(scripts), "cpu"
        self.t = [0] * self.num_envs
        self.resets = 0

    def get_observations(self):
        return TensorDict({"x": torch.zeros(self.num_envs, 1)}, batch_size=[self.num_envs])

    def step(self, actions):
        events = [s[t % len(s)] for s, t in zip(self.scripts, self.t, strict=True)]
        self.t = [0 if e == "d" else t + 1 for e, t in zip(events, self.t, strict=True)]  # a drop: a new episode
        flag = lambda c: torch.tensor([e == c for e in events])  # noqa: E731
        extras = {"success": flag("s"), "drop": flag("d"), "nonfinite": torch.zeros(self.num_envs, dtype=torch.bool)}
        return self.get_observations(), torch.zeros(self.num_envs), flag("d").long(), extras

    def reset_worlds(self, mask):
        self.resets += int(mask.sum())
        self.t = [0 if m else t for m, t in zip(mask.tolist(), self.t, strict=True)]
        return self.get_observations()


def test_goals_in_a_row_end_at_a_drop_a_timed_out_goal_or_the_cap():
    env = ScriptedEnv(["s.s.d", "s...", "s"])  # two goals then a drop; one goal then a goal timing out; always
    runs = evaluate_consecutive(env, lambda o: torch.zeros(3, 1), 6, goal_timeout=3, cap=4)
    assert runs.goals.tolist() == [2, 1, 4, 2, 1, 4]  # world-major within each round
    assert runs.end.tolist() == ["drop", "goal_timeout", "cap"] * 2
    assert env.resets >= 4  # the protocol reset the timed-out and the capped worlds (the env reset the drop)
    s = runs.summary()
    assert s["consecutive"] == pytest.approx(7 / 3) and s["goals_median"] == 2 and s["at_cap"] == pytest.approx(1 / 3)
    assert s["any_goal"] == 1.0 and s["end_drop"] == pytest.approx(1 / 3) and s["goals"] == "2 1 4 2 1 4"


def test_a_policy_that_never_reaches_a_goal_has_none_and_the_table_says_so():
    runs = evaluate_consecutive(ScriptedEnv([".", "."]), lambda o: torch.zeros(2, 1), 3, goal_timeout=5, cap=50)
    assert runs.goals.tolist() == [0, 0, 0] and set(runs.end) == {"goal_timeout"}
    md, csv_text = consecutive_table({"sphere_0.5": runs.summary()})
    assert "| sphere_0.5 | 3 | 0.00±0.00 | 0 | 0–0 | 0.0% (of 50) | 0.00±0.00% | 0.0% |" in md
    assert csv_text.splitlines()[0].startswith("object,episodes,consecutive,consecutive_ci")
    summary = GoalRuns(goals=np.array([50, 10]), end=np.array(["cap", "drop"]), cap=50).summary()
    assert summary["at_cap"] == 0.5 and summary["consecutive"] == 30.0


# 16 s; the consecutive-goal counting is unit-tested above on a scripted episode
@pytest.mark.slow
def test_the_zoo_teacher_reaches_goals_in_a_row(tmp_path, capsys):
    from tacbpm.cli import eval as eval_cli

    argv = ["--checkpoint", "zoo:teacher_sphere_0.5", "--objects", "sphere_0.5", "--protocol", "consecutive"]
    assert eval_cli.main([*argv, "--episodes", "2", "--num-envs", "2", "--out", str(tmp_path)]) == 0
    (csv_path,) = tmp_path.glob("*_consecutive.csv")
    import csv

    (row,) = csv.DictReader(csv_path.open())
    assert float(row["consecutive"]) > 1, row  # the 0.2 rad teacher holds 0.1 rad goals one after another
    assert "consecutive goals" in capsys.readouterr().out


def test_the_paper_layouts_refuse_the_consecutive_protocol(tmp_path, capsys):
    from tacbpm.cli import eval as eval_cli

    argv = ["--table", "transfer", "--runs", "a=zoo:teacher_sphere_0.5", "--protocol", "consecutive"]
    assert eval_cli.main([*argv, "--out", str(tmp_path)]) == 2
    assert "--protocol consecutive writes the per-object table" in capsys.readouterr().err
