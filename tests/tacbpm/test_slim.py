"""Zoo files: a downstream policy stores only what it learned over its prior, and comes back whole."""

import shutil
from pathlib import Path

import pytest
import torch

from tacbpm.checkpoints import pack_layers, read_checkpoint, slim_bundle, slim_policy, unpack_layers
from tacbpm.files import atomic_save, file_sha256
from tacbpm.models.latent_controller import LatentController

DATA = Path(__file__).parent / "data" / "checkpoints_f302a6a"
PRIOR = next(DATA.glob("distill/InHandAnyPose/*/prior.pt"))
POLICY = next(DATA.glob("downstream/InHandAnyPose/*/model_0.pt"))  # trained over PRIOR


@pytest.fixture
def zoo(tmp_path):
    """A zoo layout: ``priors/p.pt`` (the slim bundle) and the downstream run's checkpoint."""
    (tmp_path / "priors").mkdir()
    (tmp_path / "downstream").mkdir()
    atomic_save(slim_bundle(read_checkpoint(PRIOR)), tmp_path / "priors" / "p.pt")
    return tmp_path


def over_prior(zoo: Path, policy: dict) -> Path:
    prior = zoo / "priors" / "p.pt"
    ref = {"file": "../priors/p.pt", "sha256": file_sha256(prior)}
    return atomic_save(slim_policy(policy, base=(read_checkpoint(prior), ref)), zoo / "downstream" / "d.pt")


def trained_over(zoo: Path) -> dict:
    """The downstream checkpoint as if trained over the zoo's (packed) prior: its frozen parts are that prior's."""
    policy = read_checkpoint(POLICY)
    state = read_checkpoint(zoo / "priors" / "p.pt")["state_dict"]
    actor = policy["actor_state_dict"]
    for k in actor:
        if k.startswith(("prior.", "normalizer.")):
            actor[k] = state[k].clone()
    return policy


def test_a_policy_over_its_prior_stores_what_it_learned_and_loads_whole(zoo):
    policy = trained_over(zoo)
    path = over_prior(zoo, policy)
    stored = torch.load(path, weights_only=False)
    keys = stored["base"]["keys"]
    assert {k.split(".")[0] for k in keys} == {"prior", "normalizer"}  # frozen; the finetuned decoder is stored
    assert not any(k in stored["actor_state_dict"] for k in keys) and all(keys[k] == k for k in keys)
    assert stored["actor_state_dict"]["decoder.0.weight"].dtype == torch.int8
    alone = zoo / "alone.pt"
    atomic_save(slim_policy(policy), alone)
    assert path.stat().st_size < 0.8 * alone.stat().st_size
    whole = read_checkpoint(path)["actor_state_dict"]
    assert set(whole) == set(policy["actor_state_dict"])
    packed = unpack_layers(pack_layers(policy["actor_state_dict"]))
    for k, v in policy["actor_state_dict"].items():
        want = v if k in keys else packed[k]  # the prior's own tensors, exactly; the learned ones as packed
        assert torch.equal(whole[k].to(want), want), k


def test_a_frozen_decoder_is_not_stored_either(zoo):
    policy = trained_over(zoo)
    state = read_checkpoint(zoo / "priors" / "p.pt")["state_dict"]
    for k in policy["actor_state_dict"]:
        if k.startswith("decoder."):
            policy["actor_state_dict"][k] = state[k].float()
    stored = torch.load(over_prior(zoo, policy), weights_only=False)
    assert any(k.startswith("decoder.") for k in stored["base"]["keys"])
    assert all(k.startswith("policy.") for k in stored["actor_state_dict"] if k.endswith(".weight"))


def test_a_policy_without_its_prior_or_with_another_is_refused_by_name(zoo):
    path = over_prior(zoo, trained_over(zoo))
    moved = zoo / "copies" / "downstream" / "d.pt"  # ../priors is not there
    moved.parent.mkdir(parents=True)
    shutil.move(path, moved)
    with pytest.raises(FileNotFoundError, match=r"prior bundle \.\./priors/p\.pt .*not at"):
        read_checkpoint(moved)
    assert read_checkpoint(moved, base_dir=zoo / "downstream")  # found where it will sit
    assert read_checkpoint(moved, base_dir=zoo / "not-yet")  # a folder a landing has yet to make
    atomic_save(slim_bundle(read_checkpoint(PRIOR)) | {"meta": {"other": 1}}, zoo / "priors" / "p.pt")
    with pytest.raises(ValueError, match="was trained over the prior bundle .* another file"):
        read_checkpoint(moved, base_dir=zoo / "downstream")


def test_a_slim_bundle_keeps_its_normalizer_and_acts_as_the_original(zoo):
    full, _ = LatentController.load_bundle(PRIOR)
    slim, _ = LatentController.load_bundle(zoo / "priors" / "p.pt")
    stored = torch.load(zoo / "priors" / "p.pt", weights_only=False)["state_dict"]
    assert stored["prior.0.weight"].dtype == torch.int8 and stored["normalizer._mean"].dtype == torch.float32
    norm = full.normalizer  # states as the prior saw them: its normalizer's mean and spread
    state = norm._mean + norm._std * torch.randn(256, full.input_dim)
    with torch.no_grad():  # packed layers: within 1e-2 of the float32 actions (the executed noise is 5e-2)
        torch.testing.assert_close(slim.act_prior(state), full.act_prior(state), atol=1e-2, rtol=0)
    assert PRIOR.stat().st_size > 1.5 * (zoo / "priors" / "p.pt").stat().st_size


def test_packed_layers_are_within_half_a_step_of_the_weights():
    torch.manual_seed(0)
    state = {"mlp.0.weight": torch.randn(64, 32) * torch.logspace(-3, 1, 64)[:, None], "mlp.0.bias": torch.randn(64),
             "conv.weight": torch.randn(8, 3, 3, 3), "obs_normalizer._mean": torch.randn(32),
             "log_std": torch.zeros(4)}  # fmt: skip
    packed = pack_layers(state)
    assert packed["mlp.0.weight"].dtype == torch.int8 and packed["conv.weight"].dtype == torch.int8
    assert packed["mlp.0.bias"].dtype == torch.float16 and packed["obs_normalizer._mean"].dtype == torch.float32
    back = unpack_layers(packed)
    assert set(back) == set(state)
    for k in ("mlp.0.weight", "conv.weight"):  # per output row: a small row keeps its own precision
        step = state[k].reshape(state[k].shape[0], -1).abs().amax(dim=1) / 127
        err = (back[k] - state[k]).reshape(state[k].shape[0], -1).abs().amax(dim=1)
        assert bool((err <= step / 2 + 1e-7).all()) and back[k].dtype == torch.float32
    assert torch.equal(back["obs_normalizer._mean"], state["obs_normalizer._mean"])
    assert back["mlp.0.bias"].dtype == torch.float32  # float32 again, as the docs say
    with pytest.raises(ValueError, match="without their .int8_scale"):
        unpack_layers({**packed, "mlp.0.weight.int8_scale": None} | {"x.weight": packed["conv.weight"]})


def test_only_whole_modules_are_shared_and_a_policy_sharing_none_names_no_base(zoo):
    policy = read_checkpoint(POLICY)  # trained over the float32 PRIOR: its layers differ from the packed zoo prior's
    other = read_checkpoint(zoo / "priors" / "p.pt")
    other["state_dict"]["normalizer._mean"] = other["state_dict"]["normalizer._mean"] + 1.0  # another normalizer
    atomic_save(other, zoo / "priors" / "q.pt")
    ref = {"file": "../priors/q.pt", "sha256": file_sha256(zoo / "priors" / "q.pt")}
    slim = slim_policy(policy, base=(read_checkpoint(zoo / "priors" / "q.pt"), ref))
    assert "base" not in slim and "prior.0.weight" in slim["actor_state_dict"]  # its zero biases alone: not shared
    stored = slim_policy(policy, base=(read_checkpoint(PRIOR), {"file": "x.pt", "sha256": file_sha256(PRIOR)}))
    assert {k.split(".")[0] for k in stored["base"]["keys"]} == {"normalizer", "prior"}  # the float32 prior's


def test_frozen_parts_under_a_module_prefix_are_found(zoo):
    """The action-residual actor keeps its controller as ``controller.*``: those keys map to the bundle's."""
    policy = trained_over(zoo)
    actor = policy["actor_state_dict"]
    policy["actor_state_dict"] = {(k if k.startswith("policy.") else f"controller.{k}"): v for k, v in actor.items()}
    stored = torch.load(over_prior(zoo, policy), weights_only=False)
    assert stored["base"]["keys"]["controller.prior.0.weight"] == "prior.0.weight"
    whole = read_checkpoint(zoo / "downstream" / "d.pt")["actor_state_dict"]
    assert torch.equal(whole["controller.prior.0.weight"], actor["prior.0.weight"])
