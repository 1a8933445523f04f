"""What the HL policy and Q^z read (trainer parameters hl_policy_obs, hl_critic_obs).

The reference code's HL policy reads only the skill prior's agent-centric input and its Q^z only the
state (position and velocity); by default here both read every observation. These tests check that the
selection is exactly what the networks see, that the default leaves the networks (and so every earlier
run and checkpoint) unchanged, and that bad values fail at start-up naming the parameter.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import ADDED_PARAMS, AlgoConfig, Learner, obs_selection_idx
from skill_critic_ros.core.critics import TwinQ
from stage2_helpers import ToyPointEnv, tiny_cfg, tiny_skill_model, toy_spec

H, NZ = 4, 3


def _obs(spec, n=32, seed=0):
    g = np.random.default_rng(seed)
    return torch.from_numpy(g.uniform(spec.obs_low, spec.obs_high, (n, spec.obs_dim)).astype(np.float32))


def test_twin_q_reads_only_its_selected_features():
    spec = toy_spec()
    torch.manual_seed(0)
    q = TwinQ(spec.obs_low, spec.obs_high, NZ, (16, 16), feature_idx=[0, 1, 2, 3])
    assert q.in_dim == 4 + NZ
    obs, z = _obs(spec), torch.rand(32, NZ)
    other = obs.clone()
    other[:, 4:] = -other[:, 4:] + 1.0  # change only the features it does not read
    assert torch.equal(q(obs, z), q(other, z))
    moved = obs.clone()
    moved[:, 0] += 0.5  # ... and a feature it reads matters
    assert not torch.equal(q(obs, z), q(moved, z))
    # normalised with the selected features' own bounds: the bound corners map to -1 and +1
    corners = torch.from_numpy(np.stack([spec.obs_low, spec.obs_high]))
    x = q.inputs(corners, torch.zeros(2, NZ))[:, :4]
    assert torch.equal(x, torch.tensor([[-1.0] * 4, [1.0] * 4]))


def test_twin_q_with_every_feature_is_the_unselected_network():
    spec = toy_spec()
    torch.manual_seed(1)
    plain = TwinQ(spec.obs_low, spec.obs_high, NZ, (16,))
    torch.manual_seed(1)
    full = TwinQ(spec.obs_low, spec.obs_high, NZ, (16,), feature_idx=range(spec.obs_dim))
    assert plain.state_dict().keys() == full.state_dict().keys()  # old checkpoints load
    obs, z = _obs(spec), torch.rand(32, NZ)
    assert torch.equal(plain(obs, z), full(obs, z))
    for bad in ([], [0, 0], [spec.obs_dim]):
        with pytest.raises(ValueError, match="feature_idx"):
            TwinQ(spec.obs_low, spec.obs_high, NZ, (16,), feature_idx=bad)
    with pytest.raises(ValueError, match="6-d observation"):
        plain(obs[:, :4], z)


def test_reference_inputs_policy_reads_the_priors_inputs_and_critic_the_state():
    spec = toy_spec()
    sm = tiny_skill_model(spec, H=H, nz=NZ)
    learner = Learner(tiny_cfg("skill_critic", hl_policy_obs="prior", hl_critic_obs="pos_x, pos_y,vel_x,vel_y"),
                      spec, sm)
    hl = learner.agent.hl
    assert hl.net.feature_idx.tolist() == sm.prior.feature_idx.tolist()  # agent-centric only
    assert learner.hl.critic._feature_idx.tolist() == [0, 1, 2, 3]
    assert learner.cfg.hl_critic_obs == "pos_x,pos_y,vel_x,vel_y"  # normalised spelling (saved config)
    obs = _obs(spec)
    moved = obs.clone()
    moved[:, :2] = -moved[:, :2]  # another position, same agent-centric view
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(hl(obs), hl(moved)))
        pmu, pls = sm.prior_dist(obs)
        mu, ls = hl(obs)
        assert torch.equal(mu, pmu) and torch.equal(ls, pls)  # still starts exactly at the prior
    # the default reads everything (the position too)
    default = Learner(tiny_cfg("skill_critic"), spec, sm)
    assert default.agent.hl.net.num_features == spec.obs_dim and default.hl.critic._feature_idx is None


def test_reference_inputs_train_and_resume_identically(tmp_path):
    """A run with the reference inputs trains end to end, and its learner state round-trips exactly."""
    env = ToyPointEnv(max_episode_steps=20)
    sm = tiny_skill_model(env.spec, H=H, nz=NZ)
    cfg = tiny_cfg("skill_critic", hl_policy_obs="prior", hl_critic_obs="agent_centric", total_steps=80,
                   hl_warmup_steps=40)
    a, b = Learner(cfg, env.spec, sm), Learner(cfg, env.spec, sm)
    g = np.random.default_rng(0)
    obs = _obs(env.spec, 64, 1)
    batch = {"obs": obs, "z": torch.rand(64, NZ) * 2 - 1, "reward": torch.from_numpy(g.integers(0, 2, 64).astype(np.float32)),
             "next_obs": _obs(env.spec, 64, 2), "terminated": torch.zeros(64)}
    m = a.hl.update(batch)
    assert all(torch.isfinite(v) for v in m.values())
    b.load_state_dict(a.state_dict())
    assert torch.equal(a.hl.update(batch)["hl/q"], b.hl.update(batch)["hl/q"])


@pytest.mark.parametrize("value, message", [
    ("pos_x,,vel_x", "no empty entries"),
    ("all,pos_x", "stand alone"),
    ("pos_x,pos_x", "appears twice"),
])
def test_bad_critic_selection_fails_when_the_config_resolves(value, message):
    with pytest.raises(ValueError, match=rf"'trainer.hl_critic_obs' = .*{message}"):
        tiny_cfg("spirl", hl_critic_obs=value)


def test_unknown_label_fails_at_build_naming_the_parameter_and_the_labels():
    spec = toy_spec()
    with pytest.raises(ValueError, match=r"'trainer.hl_critic_obs' = 'range_00': unknown labels \['range_00'\]; .*goal_dx"):
        Learner(tiny_cfg("spirl", hl_critic_obs="range_00"), spec, tiny_skill_model(spec, H=H, nz=NZ))
    assert obs_selection_idx("vel_y, pos_x", spec, "p") == [0, 3]  # the observation's order
    assert obs_selection_idx("agent_centric", spec, "p") == [2, 3, 4, 5]
    with pytest.raises(ValueError, match="hl_policy_obs"):
        tiny_cfg("spirl", hl_policy_obs="position")


def test_configs_saved_before_the_parameters_mean_every_observation():
    assert ADDED_PARAMS["hl_policy_obs"] == "all" and ADDED_PARAMS["hl_critic_obs"] == "all"
    saved = tiny_cfg("spirl").to_dict()
    del saved["hl_policy_obs"], saved["hl_critic_obs"]
    cfg = AlgoConfig.from_saved(saved)
    assert (cfg.hl_policy_obs, cfg.hl_critic_obs) == ("all", "all")
