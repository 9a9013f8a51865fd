"""tools/plot_curves.py: learning curves from MCAP logs, and the same values as a CSV table."""

import csv
import subprocess
import sys

from tacbpm.logging import McapLogWriter


def test_csv_has_every_nth_iteration_of_each_tag(tmp_path, repo_root):
    run = tmp_path / "run"
    run.mkdir()
    w = McapLogWriter(str(run))
    for it in range(7):
        w.add_scalar("Train/mean_reward", float(it), it)
        if it % 2:
            w.add_scalar("Teacher/a/Attempts/success_rate", it / 10, it)
    w.stop()
    out = tmp_path / "c.csv"
    cmd = [sys.executable, "tools/plot_curves.py", "--runs", f"r={run}", "--out", str(tmp_path / "c.png")]
    cmd += ["--tags", "Train/mean_reward,Teacher/a/Attempts/success_rate", "--csv", str(out), "--every", "3"]
    done = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["iteration", "Train/mean_reward", "Teacher/a/Attempts/success_rate"]
    assert rows[1:] == [["0", "0", ""], ["3", "3", "0.3"], ["6", "6", ""]]
    assert (tmp_path / "c.png").stat().st_size > 0
