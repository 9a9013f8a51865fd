"""Small GPUs: ``--num-envs auto`` picks the most worlds that fit, and running out of memory says what would fit."""

import pytest

from tacbpm import memory
from tacbpm.config import AgentCfg

GIB = 1024.0


def card(monkeypatch, free_gib, total_gib):
    monkeypatch.setattr(memory, "free_device_mib", lambda device: (free_gib * GIB, total_gib * GIB))


def valid_for(agent, partitions=1):
    def ok(n):
        try:
            agent.validate(n // partitions)
        except ValueError:
            return False
        return True

    return ok


def test_auto_keeps_the_config_where_it_fits_and_shrinks_it_where_not(monkeypatch):
    from tacbpm.config_io import read_preset

    teacher = AgentCfg(**{k: v for k, v in read_preset("teacher_sphere")["agent"].items()})
    per_1k = memory.mib_per_1k_worlds(teacher.num_steps_per_env)
    assert 600 < per_1k < 700  # 520 MiB of env and the rollout's storage at horizon 16
    card(monkeypatch, 75, 80)  # an H100: the preset's 8192 worlds, never more
    assert memory.fit_num_envs("cuda:0", 8192, num_steps=16, step=1, valid=valid_for(teacher))[0] == 8192
    card(monkeypatch, 11.2, 12)  # a 12 GB card: the eight teachers' 32768 worlds do not fit
    n, line = memory.fit_num_envs("cuda:0", 32768, num_steps=16, step=8, valid=valid_for(teacher, 8))
    assert n % 8 == 0 and n * per_1k / 1000 <= 11.2 * GIB * (1 - memory.MARGIN) and n > 10000
    assert "11.2 of 12.0 GiB free" in line and "the config asks for 32768" in line
    card(monkeypatch, 23, 24)  # a 24 GB card: about twice that
    assert memory.fit_num_envs("cuda:0", 32768, num_steps=16, step=8, valid=valid_for(teacher, 8))[0] > 2 * 0.95 * n


def test_the_estimate_covers_what_the_h200_smoke_measured():
    """69eb445's smoke: one iteration of downstream_paper at 8192 worlds peaked at 6043 MiB (nvidia-smi), where the
    per-world figures alone said 4768 (``results/campaign/attempts.jsonl``, ``results/campaign/logs/``)."""
    from tacbpm.config_io import read_preset

    horizon = read_preset("downstream_paper")["agent"]["num_steps_per_env"]
    estimate = memory.mib_per_1k_worlds(horizon) * 8.192 + memory.FIXED_MIB
    assert 6043 <= estimate <= 1.1 * 6043


def test_auto_respects_the_batch_sizes_and_says_when_nothing_fits(monkeypatch):
    paper = AgentCfg(num_steps_per_env=8, mini_batch_size=32768)  # batches of 8 x N must split into 32768s
    card(monkeypatch, 4.5, 8)
    n, _ = memory.fit_num_envs("cuda:0", 8192, num_steps=8, step=1, valid=valid_for(paper))
    assert n == 4096  # the largest multiple of 4096 under the ~6.7k that fit
    card(monkeypatch, 1.5, 2)
    with pytest.raises(ValueError, match="no count up to .* suits the config's batch sizes"):
        memory.fit_num_envs("cuda:0", 8192, num_steps=8, step=1, valid=valid_for(paper))
    assert memory.fit_num_envs("cpu", 64, num_steps=8, step=1, valid=valid_for(paper)) == (
        64, "--num-envs auto: 64 worlds (the config's; on cpu no device memory to plan)")  # fmt: skip


def test_out_of_memory_is_recognised_and_named_with_what_fits(monkeypatch):
    import torch

    assert memory.is_out_of_memory(RuntimeError("Failed to allocate 123 bytes on device 'cuda:0'"))  # Warp's
    assert memory.is_out_of_memory(torch.cuda.OutOfMemoryError("CUDA out of memory. Tried to allocate 2 GiB"))
    assert not memory.is_out_of_memory(RuntimeError("shape mismatch"))
    card(monkeypatch, 3.0, 12)
    monkeypatch.setattr(torch.cuda, "empty_cache", lambda: None)
    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    line = memory.out_of_memory_line(RuntimeError("Failed to allocate 123 bytes on device 'cuda:0'"))
    assert "3.0 of 12.0 GiB of cuda:0 are free now, about 2032 worlds" in line and "--num-envs auto" in line


def test_auto_on_the_cpu_keeps_the_config_and_logs_it(capsys):
    from tacbpm.cli.train import parse_args

    args = parse_args(["--preset", "teacher_sphere", "--device", "cpu", "--num-envs", "auto"])
    assert args.env.scene.num_envs == 8192
    assert "--num-envs auto: 8192 worlds (the config's; on cpu" in capsys.readouterr().out


def test_a_world_count_the_host_cannot_hold_is_refused_before_anything_is_built(monkeypatch):
    """Was: ``--num-envs 2000000`` on the CPU ran until the kernel's out-of-memory killer ended it."""
    from tacbpm.cli.train import parse_args

    monkeypatch.setattr(memory, "available_host_mib", lambda: 24 * 1024.0)  # the 24 GiB CI machine
    with pytest.raises(ValueError, match=r"--num-envs 2000000 needs about .* GiB of host memory .* 24.0 GiB are "
                       r"available: at most about \d+ worlds fit on the CPU"):  # fmt: skip
        parse_args(["--device", "cpu", "--num-envs", "2000000"])
    assert parse_args(["--device", "cpu", "--num-envs", "8192"]).env.scene.num_envs == 8192
    assert memory.available_host_mib() is None or memory.available_host_mib() > 0
