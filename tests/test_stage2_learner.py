"""Learner and Agent: initialisation from the priors, warm-up, dual descent, schedule, every algorithm."""
import copy

import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import ALGOS, Agent, Learner
from skill_critic_ros.core.distributions import diag_gaussian_kl
from skill_critic_ros.core.io import CheckpointMismatchError
from skill_critic_ros.core.ll import one_hot_k
from skill_critic_ros.core.objectives import action_prior_kl, temperature_loss
from stage2_helpers import ToyPointEnv, random_ll_batch, tiny_cfg, tiny_skill_model, toy_spec

H, NZ = 4, 3


def _collect(learner, env, n, seed=0):
    """Run the agent in ``env`` for n steps, feeding the learner; updates as the schedule says."""
    asm = learner.make_assembler()
    obs, _ = env.reset(seed=seed)
    k, z, metrics = 0, np.zeros(0, np.float32), {}
    for step in range(1, n + 1):
        if learner.agent.hierarchical and k == 0:
            z = learner.agent.select_skill(obs)
        a = learner.agent.act(obs, z, k)
        nxt, r, term, trunc, _ = env.step(a)
        learner.add(asm.add_tick(obs, z, k, a, r, nxt, term, trunc))
        k = (k + 1) % learner.H
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            k = 0
        n_hl, n_ll = learner.updates_due(step)
        if n_hl or n_ll:
            metrics.update(learner.update(n_hl, n_ll))
    return metrics


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _inputs(spec, n=64, seed=0):
    g = np.random.default_rng(seed)
    obs = torch.from_numpy(g.uniform(spec.obs_low, spec.obs_high, (n, spec.obs_dim)).astype(np.float32))
    z = torch.from_numpy(g.uniform(-2, 2, (n, NZ)).astype(np.float32))
    k = torch.from_numpy(g.integers(0, H, n))
    return obs, z, k


def test_policies_start_exactly_at_their_priors():
    spec = toy_spec()
    sm = tiny_skill_model(spec, H=H, nz=NZ)
    learner = Learner(tiny_cfg("skill_critic", log_sigma_a=-3.0), spec, sm)
    obs, z, k = _inputs(spec)
    with torch.no_grad():
        mean, log_std = learner.agent.ll(obs, z, one_hot_k(k, H))
        torch.testing.assert_close(mean, sm.decode(obs, z, k), rtol=0, atol=1e-6)
        assert torch.equal(log_std, torch.full_like(log_std, -3.0))
        kl_a = action_prior_kl(mean, log_std, learner.ll.prior_mean(obs, z, one_hot_k(k, H)), -3.0)
        assert kl_a.abs().max() < 1e-6
        mu, ls = learner.agent.hl(obs)
        pmu, pls = sm.prior_dist(obs)
        torch.testing.assert_close(mu, pmu, rtol=0, atol=1e-6)
        torch.testing.assert_close(ls, pls, rtol=0, atol=1e-6)
        assert diag_gaussian_kl(mu, ls, pmu, pls).abs().max() < 1e-6
        u = torch.randn(64, NZ) * 3
        assert torch.equal(learner.agent.hl.squash(u), sm.squash_z(u))  # same skill space as the decoder's
    # the policies read the position (all observations), the priors did not
    assert learner.agent.ll.net.num_features == spec.obs_dim > sm.decoder.num_features
    assert learner.agent.hl.net.num_features == spec.obs_dim > sm.prior.num_features
    # ... and the priors are frozen copies, not the trained networks
    assert not any(p.requires_grad for p in learner.ll.prior.parameters())
    assert learner.ll.prior is not sm.decoder and learner.hl.prior is not sm.prior


def test_ll_untouched_during_warmup_then_fine_tuned():
    env = ToyPointEnv(max_episode_steps=20)
    sm = tiny_skill_model(env.spec, H=H, nz=NZ)
    learner = Learner(tiny_cfg("skill_critic", hl_warmup_steps=60, learning_starts=8), env.spec, sm)
    ll_policy, ll_critic, hl_policy = (_params(m) for m in (learner.ll.policy, learner.ll.critic, learner.hl.policy))
    _collect(learner, env, 59)  # the last warm-up step
    assert learner.hl.updates > 0 and learner.ll.updates == 0
    assert all(torch.equal(a, b) for a, b in zip(ll_policy, _params(learner.ll.policy)))
    assert all(torch.equal(a, b) for a, b in zip(ll_critic, _params(learner.ll.critic)))
    assert not all(torch.equal(a, b) for a, b in zip(hl_policy, _params(learner.hl.policy)))
    # during the warm-up the agent acts with the decoder mean, exactly (not only up to rounding)
    obs, z, k = _inputs(env.spec, n=1)
    assert not learner.agent.ll_finetune
    a = learner.agent.act(obs[0].numpy(), z[0].numpy(), int(k[0]))
    with torch.no_grad():
        assert np.array_equal(a, torch.tanh(sm.decode(obs, z, k))[0].numpy())
    # warm-up over: the LL trains and the agent samples from its policy
    learner.updates_due(60)
    assert learner.agent.ll_finetune
    n_hl, n_ll = learner.updates_due(100)
    assert n_ll > 0
    learner.update(n_hl, n_ll)
    assert not all(torch.equal(a, b) for a, b in zip(ll_policy, _params(learner.ll.policy)))


def test_ll_policy_delay_trains_only_the_critic_first():
    """ll_policy_delay_steps: after the warm-up Q^a learns alone (pi_a and alpha_a held) for that many
    env steps, then all three learn; 0 (Alg. 1) trains the policy from the first LL update."""
    env = ToyPointEnv(max_episode_steps=20)
    sm = tiny_skill_model(env.spec, H=H, nz=NZ)
    learner = Learner(tiny_cfg("skill_critic", hl_warmup_steps=40, learning_starts=8, ll_policy_delay_steps=40),
                      env.spec, sm)
    policy0, critic0 = _params(learner.ll.policy), _params(learner.ll.critic)
    alpha0 = learner.ll.log_alpha.detach().clone()
    _collect(learner, env, 60)
    n_hl, n_ll = learner.updates_due(79)  # the last step of the delay
    learner.update(n_hl, n_ll)
    assert learner.ll.updates > 0 and learner.in_ll_policy_delay(79) and not learner.in_ll_policy_delay(80)
    assert all(torch.equal(a, b) for a, b in zip(policy0, _params(learner.ll.policy)))
    assert torch.equal(alpha0, learner.ll.log_alpha.detach())
    assert not all(torch.equal(a, b) for a, b in zip(critic0, _params(learner.ll.critic)))
    n_hl, n_ll = learner.updates_due(90)
    learner.update(n_hl, n_ll)
    assert not all(torch.equal(a, b) for a, b in zip(policy0, _params(learner.ll.policy)))
    assert not torch.equal(alpha0, learner.ll.log_alpha.detach())
    # without a delay the first LL update already moves the policy
    plain = Learner(tiny_cfg("skill_critic", hl_warmup_steps=40, learning_starts=8), env.spec, sm)
    p0 = _params(plain.ll.policy)
    _collect(plain, env, 50)
    assert plain.ll.updates > 0
    assert not all(torch.equal(a, b) for a, b in zip(p0, _params(plain.ll.policy)))


def test_skill_critic_warmup_is_spirl_bit_for_bit():
    """Alg. 1 lines 1-13: during the HL warm-up Skill-Critic is SPiRL (the LL at the decoder mean, the same
    HL updates), so with one seed both collect the same data and learn the same HL, to the last bit. The
    two methods then differ only by what the joint phase adds. (The widened LL policy equals the decoder
    only up to float rounding, which would let the runs drift apart chaotically.)"""
    env_sc, env_sp = ToyPointEnv(max_episode_steps=20), ToyPointEnv(max_episode_steps=20)
    sm = tiny_skill_model(env_sc.spec, H=H, nz=NZ)
    sc = Learner(tiny_cfg("skill_critic", hl_warmup_steps=1000, learning_starts=8), env_sc.spec, sm)
    sp = Learner(tiny_cfg("spirl", hl_warmup_steps=1000, learning_starts=8), env_sp.spec, sm)
    m_sc, m_sp = _collect(sc, env_sc, 150), _collect(sp, env_sp, 150)
    assert sc.hl.updates == sp.hl.updates > 0 and sc.ll.updates == 0
    assert len(sc.replay_hl) == len(sp.replay_hl) > 0
    for name in sc.replay_hl.fields:
        assert np.array_equal(sc.replay_hl.column(name), sp.replay_hl.column(name)), name
    a, b = sc.hl.state_dict(), sp.hl.state_dict()
    for part in ("policy", "critic", "critic_target"):
        assert a[part].keys() == b[part].keys()
        assert all(torch.equal(a[part][n], b[part][n]) for n in a[part]), part
    assert torch.equal(a["log_alpha"], b["log_alpha"])
    hl_keys = [key for key in m_sp if key.startswith("hl/")]
    assert hl_keys and all(float(m_sc[key]) == float(m_sp[key]) for key in hl_keys)


def test_dual_descent_moves_alpha_towards_the_target():
    log_alpha = torch.zeros((), requires_grad=True)
    temperature_loss(log_alpha, torch.tensor([5.0, 7.0]), target=1.0).backward()
    assert log_alpha.grad < 0  # KL above target: descending raises alpha
    log_alpha.grad = None
    temperature_loss(log_alpha, torch.tensor([0.1]), target=1.0).backward()
    assert log_alpha.grad > 0  # below: lowers alpha

    spec = toy_spec()
    sm = tiny_skill_model(spec, H=H, nz=NZ)
    batch = random_ll_batch(32, spec, NZ, H)
    for delta, direction in ((1e-3, +1), (1e3, -1)):
        learner = Learner(tiny_cfg("skill_critic", delta_a=delta, delta_z=delta), spec, sm)
        with torch.no_grad():  # move the policies away from the priors: KL > 0
            learner.ll.policy.log_std_head.bias.add_(0.5)
            learner.hl.policy.net.mlp.last_layer.bias[NZ:].add_(0.5)
        a0, z0 = float(learner.ll.alpha), float(learner.hl.alpha)
        hl_batch = {n: batch[n] for n in ("obs", "z", "reward", "next_obs", "terminated")}
        m_hl = learner.hl.update(hl_batch)
        m_ll = learner.ll.update(batch, learner.hl)
        assert (m_ll["ll/kl"] > delta) == (direction > 0) and (m_hl["hl/kl"] > delta) == (direction > 0)
        assert np.sign(float(learner.ll.alpha) - a0) == direction
        assert np.sign(float(learner.hl.alpha) - z0) == direction


def test_updates_due_follows_the_schedule():
    spec = toy_spec()
    cfg = tiny_cfg("skill_critic", learning_starts=10, hl_warmup_steps=50, hl_updates_per_skill=2.0,
                   ll_updates_per_step=0.5)
    learner = Learner(cfg, spec, tiny_skill_model(spec, H=H, nz=NZ))
    assert learner.updates_due(100) == (0, 0)  # empty replay: nothing to learn from
    learner.replay_hl.add({"obs": np.zeros(6), "z": np.zeros(NZ), "reward": 0.0, "next_obs": np.zeros(6),
                           "terminated": 0.0, "length": 4})
    learner.replay_ll.add({k: v[0].numpy() for k, v in random_ll_batch(1, spec, NZ, H).items()})
    assert learner.updates_due(10) == (0, 0)
    assert learner.updates_due(30) == (2 * 20 // 4, 0)  # warm-up: HL only
    assert learner.updates_due(50) == (2 * 40 // 4, 0)
    assert learner.updates_due(60) == (25, 5)  # 0.5 per env step after the warm-up
    learner.update(3, 2)
    assert learner.updates_due(60) == (22, 3)  # owed minus done


@pytest.mark.parametrize(
    "algo,overrides",
    [(a, {}) for a in ALGOS]
    + [
        ("skill_critic", {"qa_target": "independent"}),
        ("skill_critic", {"ll_prior": "uniform"}),
        ("skill_critic", {"arrival_regulariser": "ll"}),
    ],
)
def test_every_algorithm_trains_end_to_end_with_finite_losses(algo, overrides):
    env = ToyPointEnv(max_episode_steps=25)
    cfg = tiny_cfg(algo, hl_warmup_steps=20, learning_starts=8, **overrides)
    learner = Learner(cfg, env.spec, tiny_skill_model(env.spec, H=H, nz=NZ) if cfg.hierarchical else None)
    if algo == "bc_sac":
        class Demos:
            observations = np.random.default_rng(0).uniform(-1, 1, (64, 6)).astype(np.float32)
            actions = np.tanh(observations[:, :2])

        before = _params(learner.agent.flat)
        assert np.isfinite(learner.pretrain(Demos())["bc/loss"])
        assert not all(torch.equal(a, b) for a, b in zip(before, _params(learner.agent.flat)))
    metrics = _collect(learner, env, 70)
    expected = {"ll/critic_loss", "ll/policy_loss", "ll/q", "ll/alpha"} if algo != "spirl" else set()
    if cfg.hierarchical:
        expected |= {"hl/critic_loss", "hl/policy_loss", "hl/q", "hl/kl", "hl/alpha"}
    assert expected <= set(metrics), sorted(metrics)
    assert all(np.isfinite(v) for v in metrics.values()), metrics
    if algo == "spirl":
        assert learner.ll is None and learner.replay_ll is None  # the decoder is never trained


def test_agent_weights_round_trip_to_a_fresh_agent():
    env = ToyPointEnv(max_episode_steps=25)
    sm = tiny_skill_model(env.spec, H=H, nz=NZ)
    cfg = tiny_cfg("skill_critic", hl_warmup_steps=10)
    learner = Learner(cfg, env.spec, sm)
    _collect(learner, env, 60)
    node_agent = Agent.build(cfg, env.spec, sm, seed=99)  # what a skill_selector / ll_policy node holds
    node_agent.load_hl_state_dict(learner.agent.hl_state_dict())
    node_agent.load_ll_state_dict(learner.agent.ll_state_dict())
    assert node_agent.ll_finetune
    obs, _ = env.reset(seed=3)
    z = learner.agent.select_skill(obs, deterministic=True)
    np.testing.assert_array_equal(node_agent.select_skill(obs, deterministic=True), z)
    np.testing.assert_array_equal(node_agent.act(obs, z, 2, deterministic=True), learner.agent.act(obs, z, 2, True))
    assert z.dtype == np.float32 and z.shape == (NZ,)
    spirl = Agent.build(tiny_cfg("spirl"), env.spec, sm)
    with pytest.raises(CheckpointMismatchError):
        spirl.load_ll_state_dict(learner.agent.ll_state_dict())
    flat = Agent.build(tiny_cfg("sac"), env.spec)
    assert flat.select_skill(obs).shape == (0,)
    with pytest.raises(CheckpointMismatchError):
        flat.load_hl_state_dict(learner.agent.hl_state_dict())


def test_learner_state_round_trip_continues_identically():
    env = ToyPointEnv(max_episode_steps=25)
    sm = tiny_skill_model(env.spec, H=H, nz=NZ)
    cfg = tiny_cfg("skill_critic", hl_warmup_steps=10)
    a = Learner(cfg, env.spec, sm)
    _collect(a, env, 50)
    b = Learner(cfg, env.spec, sm)
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    ma, mb = a.update(3, 3), b.update(3, 3)
    assert ma == mb
    for pa, pb in zip(_params(a.ll.critic) + _params(a.hl.policy), _params(b.ll.critic) + _params(b.hl.policy)):
        assert torch.equal(pa, pb)
    other = Learner(tiny_cfg("spirl"), env.spec, sm)
    with pytest.raises(CheckpointMismatchError, match="algo"):
        other.load_state_dict(a.state_dict())


def test_hierarchical_algorithms_require_a_skill_model_and_a_unit_action_box():
    spec = toy_spec()
    with pytest.raises(ValueError, match="skill_checkpoint"):
        Learner(tiny_cfg("skill_critic"), spec, None)
    import dataclasses

    wide = dataclasses.replace(spec, act_low=np.full(2, -2.0, np.float32), act_high=np.full(2, 2.0, np.float32))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        Learner(tiny_cfg("sac"), wide, None)


def test_agent_rejects_malformed_inputs_with_clear_errors():
    spec = toy_spec()
    agent = Agent.build(tiny_cfg("skill_critic"), spec, tiny_skill_model(spec, H=H, nz=NZ))
    obs = np.zeros(6, np.float32)
    z = agent.select_skill(obs)
    with pytest.raises(ValueError, match="observation must be 6"):
        agent.select_skill(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        agent.act(np.full(6, np.nan), z, 0)
    with pytest.raises(ValueError, match="skill z must be 3"):
        agent.act(obs, np.zeros(4), 0)
    with pytest.raises(ValueError, match="time index"):
        agent.act(obs, z, H)
    frozen = obs.copy()
    frozen.flags.writeable = False  # e.g. an array viewing a ROS message buffer
    assert agent.act(frozen, z, 0).shape == (2,)


def test_policy_sync_points_are_the_interval_and_the_end_of_warmup():
    spec = toy_spec()
    learner = Learner(tiny_cfg("skill_critic", policy_sync_interval=50, hl_warmup_steps=120), spec,
                      tiny_skill_model(spec, H=H, nz=NZ))
    assert [learner.next_policy_sync(n) for n in (0, 49, 50, 99, 100, 119, 120, 149)] == [50, 50, 100, 100, 120, 120, 150, 150]
    flat = Learner(tiny_cfg("sac", policy_sync_interval=50, hl_warmup_steps=120), spec)
    assert flat.next_policy_sync(100) == 150  # no warm-up for flat SAC
