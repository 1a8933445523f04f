"""What skill_critic's LL policy and Q^a read (trainer parameters ll_policy_obs, ll_critic_obs).

The reference code's LL policy is the decoder itself, reading only the decoder's (agent-centric) inputs,
and its Q^a reads the state (position and velocity) with z, k and a; by default here both read every
observation. These tests check that the selection is exactly what the networks see, that the narrow
policy still starts at the decoder (KL_a = 0), that such a run trains, resumes exactly and can fork from a
default warm-up, that the default leaves every earlier run and checkpoint unchanged, and that bad values
fail at start-up naming the parameter.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import ADDED_PARAMS, AlgoConfig, Learner
from skill_critic_ros.core.io import CheckpointMismatchError, safe_torch_load
from skill_critic_ros.core.ll import one_hot_k
from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state, run_training
from stage2_helpers import ToyPointEnv, assert_same_state, tiny_cfg, tiny_skill_model, toy_spec

H, NZ = 4, 3
REFERENCE = dict(ll_policy_obs="decoder", ll_critic_obs="pos_x, pos_y,vel_x,vel_y")


def _obs(spec, n=32, seed=0):
    g = np.random.default_rng(seed)
    return torch.from_numpy(g.uniform(spec.obs_low, spec.obs_high, (n, spec.obs_dim)).astype(np.float32))


def _run(cfg, sm):
    return run_training(cfg, env=ToyPointEnv(30), eval_env=ToyPointEnv(30), skill_model=sm, write=lambda s: None)


def test_reference_inputs_policy_reads_the_decoders_inputs_and_critic_the_state():
    spec = toy_spec()
    sm = tiny_skill_model(spec, H=H, nz=NZ)
    learner = Learner(tiny_cfg("skill_critic", **REFERENCE), spec, sm)
    pi = learner.agent.ll
    assert pi.net.feature_idx.tolist() == sm.decoder.feature_idx.tolist() == [2, 3, 4, 5]  # agent-centric only
    assert learner.ll.critic._feature_idx.tolist() == [0, 1, 2, 3]
    assert learner.ll.critic.in_dim == 4 + NZ + H + spec.act_dim
    assert learner.cfg.ll_critic_obs == "pos_x,pos_y,vel_x,vel_y"  # normalised spelling (saved config)
    obs, z, k = _obs(spec), torch.rand(32, NZ) * 2 - 1, one_hot_k(torch.arange(32) % H, H)
    moved = obs.clone()
    moved[:, :2] = -moved[:, :2]  # another position, same agent-centric view
    with torch.no_grad():
        assert all(torch.equal(x, y) for x, y in zip(pi(obs, z, k), pi(moved, z, k)))
        mean, log_std = pi(obs, z, k)
        assert torch.equal(mean, sm.decoder(obs, z, k))  # still starts exactly at the decoder
        assert torch.all(log_std == learner.cfg.log_sigma_a)
        a = torch.rand(32, spec.act_dim) * 2 - 1
        q = learner.ll.critic(obs, z, k, a)
        other = obs.clone()
        other[:, 4:] = -other[:, 4:] + 1.0  # only features Q^a does not read
        assert all(torch.equal(x, y) for x, y in zip(q, learner.ll.critic(other, z, k, a)))
        assert not all(torch.equal(x, y) for x, y in zip(q, learner.ll.critic(moved, z, k, a)))
    # the default reads everything (the position too), as before the parameters existed
    default = Learner(tiny_cfg("skill_critic"), spec, sm)
    assert default.agent.ll.net.num_features == spec.obs_dim and default.ll.critic._feature_idx is None


def test_reference_inputs_train_and_resume_exactly(tmp_path):
    """A skill_critic run with the reference LL inputs trains its LL, and N steps in one go equal N/2 +
    resume + N/2 bit for bit (mid-episode, mid-skill)."""
    sm = tiny_skill_model(ToyPointEnv().spec, H=H, nz=NZ)
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10, **REFERENCE)
    full = _run(tiny_cfg("skill_critic", total_steps=110, run_dir=str(tmp_path / "full"), **common), sm)
    _run(tiny_cfg("skill_critic", total_steps=55, run_dir=str(tmp_path / "split"), **common), sm)
    split = _run(tiny_cfg("skill_critic", total_steps=110, run_dir=str(tmp_path / "split"), resume=True, **common), sm)
    assert full["learner"].ll.updates > 0
    assert all(torch.isfinite(v).all() for v in full["learner"].ll.critic.state_dict().values())
    a, b = full["learner"].state_dict(), split["learner"].state_dict()
    a.pop("config"), b.pop("config")
    assert_same_state(a, b)


def test_a_default_warmup_forks_to_the_reference_ll_inputs(tmp_path):
    """The LL does nothing in the warm-up and is rebuilt at a fork, so a fork may change what it reads; what
    the HL reads it may not (the warm-up trained the HL with it)."""
    spec = ToyPointEnv().spec
    sm = tiny_skill_model(spec, H=H, nz=NZ)
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10, total_steps=60)
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), warmup_checkpoint=True, **common), sm)
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    cfg = tiny_cfg("skill_critic", run_dir=str(tmp_path / "fork"), resume=True, **REFERENCE, **common)
    state = fork_state(warm, cfg, spec, sm)
    assert state["config"]["ll_policy_obs"] == "decoder"
    for agent in (state["learner"]["agent"], state["acting_agent"]):  # the narrow policy: 4 features
        assert agent["ll"]["ll.net.feature_idx"].tolist() == [2, 3, 4, 5]
    assert state["learner"]["ll"]["critic"]["_feature_idx"].tolist() == [0, 1, 2, 3]
    assert_same_state(state["learner"]["hl"], warm["learner"]["hl"])
    (tmp_path / "fork").mkdir()
    torch.save(state, tmp_path / "fork" / "checkpoint.pt")
    out = _run(cfg, sm)
    assert out["env_steps"] == 60 and out["learner"].ll.updates > 0
    assert out["learner"].agent.ll.net.num_features == 4
    with pytest.raises(CheckpointMismatchError, match="hl_policy_obs"):
        fork_state(warm, dataclasses.replace(cfg, hl_policy_obs="prior"), spec, sm)


@pytest.mark.parametrize("value, message", [
    ("pos_x,,vel_x", "no empty entries"),
    ("agent_centric,pos_x", "stand alone"),
    ("vel_y,vel_y", "appears twice"),
])
def test_bad_critic_selection_fails_when_the_config_resolves(value, message):
    with pytest.raises(ValueError, match=rf"'trainer.ll_critic_obs' = .*{message}"):
        tiny_cfg("skill_critic", ll_critic_obs=value)


def test_bad_values_fail_naming_the_parameter():
    spec = toy_spec()
    with pytest.raises(ValueError, match=r"'trainer.ll_critic_obs' = 'range_00': unknown labels \['range_00'\]; .*goal_dx"):
        Learner(tiny_cfg("skill_critic", ll_critic_obs="range_00"), spec, tiny_skill_model(spec, H=H, nz=NZ))
    with pytest.raises(ValueError, match="ll_policy_obs"):
        tiny_cfg("skill_critic", ll_policy_obs="prior")


def test_configs_saved_before_the_parameters_mean_every_observation():
    assert ADDED_PARAMS["ll_policy_obs"] == "all" and ADDED_PARAMS["ll_critic_obs"] == "all"
    saved = tiny_cfg("skill_critic").to_dict()
    del saved["ll_policy_obs"], saved["ll_critic_obs"]
    cfg = AlgoConfig.from_saved(saved)
    assert (cfg.ll_policy_obs, cfg.ll_critic_obs) == ("all", "all")
