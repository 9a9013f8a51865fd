"""tools/run_state.py: runs packed into pieces and restored; finished runs travel without optimizer state."""

import subprocess
import sys

import torch
import yaml


def fake_run(folder, iterations, done):
    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text(yaml.safe_dump({"agent": {"max_iterations": iterations}}))
    (folder / "log.mcap").write_bytes(b"log")
    big = {"exp_avg": torch.randn(400_000)}  # 1.6 MB: several 1-MiB pieces
    for it in range(done):
        torch.save(
            {"iter": it, "env_steps": 8 * (it + 1), "actor": torch.ones(3), "optimizer_state_dict": big},
            folder / f"model_{it}.pt",
        )


def test_pack_and_unpack(tmp_path, repo_root):
    root = tmp_path / "runs" / "pipeline"
    root.mkdir(parents=True)
    (root / "pipeline.yaml").write_text("preset: fast\n")
    fake_run(root / "runs" / "a_finished", iterations=2, done=2)
    fake_run(root / "runs" / "b_paused", iterations=5, done=2)

    def tool(*args):
        done = subprocess.run(
            [sys.executable, "tools/run_state.py", *args], cwd=repo_root, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr[-2000:]

    tool("pack", str(root), str(tmp_path / "out"), "--name", "st", "--part-mib", "1")
    pieces = sorted((tmp_path / "out").glob("st.tar.part-*"))
    assert len(pieces) >= 2 and all(p.stat().st_size <= 2**20 for p in pieces)
    tool("unpack", str(tmp_path / "out"), str(tmp_path / "back"), "--name", "st")
    back = tmp_path / "back" / "pipeline"
    assert (back / "pipeline.yaml").read_text() == "preset: fast\n"
    finished = torch.load(back / "runs" / "a_finished" / "model_1.pt", weights_only=False)
    paused = torch.load(back / "runs" / "b_paused" / "model_1.pt", weights_only=False)
    assert "optimizer_state_dict" not in finished and finished["iter"] == 1
    assert torch.equal(
        paused["optimizer_state_dict"]["exp_avg"],
        torch.load(root / "runs" / "b_paused" / "model_1.pt", weights_only=False)["optimizer_state_dict"]["exp_avg"],
    )
    assert not (back / "runs" / "a_finished" / "model_0.pt").exists()  # only the newest checkpoint travels
    assert (back / "runs" / "b_paused" / "log.mcap").read_bytes() == b"log"
