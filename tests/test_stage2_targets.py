"""Bellman targets on hand-built batches: eq. spirl_bellman, eq. Qat, eq. Qatau and their selection."""
import math

import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import Learner
from skill_critic_ros.core.targets import (
    arrival_mask,
    hl_q_target,
    qa_target,
    qa_target_upon_arrival,
    qa_target_within_skill,
    sac_q_target,
)
from skill_critic_ros.core.transitions import TransitionAssembler
from stage2_helpers import tiny_cfg, tiny_skill_model, toy_spec

H, NZ, A = 4, 3, 2
GAMMA, GAMMA_Z = 0.9, 0.8
ALPHA_A, ALPHA_Z = 0.5, 2.0
C_A, C_Z = 3.0, 7.0  # constant outputs of the target critics
D_A, D_Z = 0.3, 0.2  # log-std offsets of the policies from their priors


def _gauss_kl_of_log_std_shift(d: float, dims: int) -> float:
    """KL(N(m, e^{s+d}) || N(m, e^s)) summed over dims: -d + (e^{2d} - 1) / 2 per dim."""
    return dims * (-d + (math.exp(2 * d) - 1) / 2)


KL_A = _gauss_kl_of_log_std_shift(D_A, A)
KL_Z = _gauss_kl_of_log_std_shift(D_Z, NZ)


def test_pure_targets_on_hand_numbers():
    r = torch.tensor([1.0, 0.0, 2.0])
    d = torch.tensor([0.0, 0.0, 1.0])
    # eq. spirl_bellman: 1 + 0.8 * (5 - 2 * 0.5)
    assert hl_q_target(r, d, 0.8, torch.tensor([5.0, 5.0, 5.0]), 2.0, torch.full((3,), 0.5)).tolist() == pytest.approx(
        [1 + 0.8 * 4, 0.8 * 4, 2.0]
    )
    assert qa_target_upon_arrival(r, d, 0.9, torch.full((3,), 4.0), torch.full((3,), 1.0)).tolist() == pytest.approx(
        [1 + 0.9 * 3, 0.9 * 3, 2.0]
    )
    assert qa_target_within_skill(r, d, 0.9, torch.full((3,), 4.0), 0.5, torch.full((3,), 2.0)).tolist() == pytest.approx(
        [1 + 0.9 * 3, 0.9 * 3, 2.0]
    )
    assert sac_q_target(r, d, 0.5, torch.full((3,), 2.0), 0.1, torch.full((3,), -1.0)).tolist() == pytest.approx(
        [1 + 0.5 * 2.1, 0.5 * 2.1, 2.0]
    )


def test_qa_target_picks_per_sample_by_beta():
    k = torch.tensor([0, 3, 2, 3])
    beta = arrival_mask(k, H, "skill_critic")
    assert beta.tolist() == [False, True, False, True]
    r, d = torch.tensor([1.0, 1.0, 1.0, 1.0]), torch.zeros(4)
    within = (torch.tensor([10.0, 10.0, 10.0, 10.0]), 1.0, torch.ones(4))  # next value 9
    arrival = (torch.tensor([20.0, 30.0]), torch.tensor([0.0, 5.0]))  # next values 20, 25
    y = qa_target(r, d, 0.5, beta, within, arrival)
    assert y.tolist() == pytest.approx([1 + 4.5, 1 + 10.0, 1 + 4.5, 1 + 12.5])
    y_ind = qa_target(r, d, 0.5, arrival_mask(k, H, "independent"), within, None)
    assert y_ind.tolist() == pytest.approx([5.5] * 4)
    with pytest.raises(ValueError, match="upon-arrival"):
        qa_target(r, d, 0.5, beta, within, None)
    with pytest.raises(ValueError, match="qa_target mode"):
        arrival_mask(k, H, "bogus")


def _learner(**overrides) -> Learner:
    spec = toy_spec()
    cfg = tiny_cfg("skill_critic", gamma=GAMMA, gamma_z=GAMMA_Z, alpha_a_init=ALPHA_A, alpha_z_init=ALPHA_Z,
                   log_sigma_a=-3.0, **overrides)
    learner = Learner(cfg, spec, tiny_skill_model(spec, H=H, nz=NZ))
    with torch.no_grad():
        # target critics output constants: twin 1 = C, twin 2 = C + 1 (so min picks C)
        for critic, c in ((learner.ll.critic_target, C_A), (learner.hl.critic_target, C_Z)):
            for i, layers in enumerate(critic.nets):
                layers[-1].weight.zero_()
                layers[-1].bias.fill_(c + i)
        # policies = priors except for a known log-std offset: KL_a and KL_z are known constants
        learner.ll.policy.log_std_head.bias.add_(D_A)
        learner.hl.policy.net.mlp.last_layer.bias[NZ:].add_(D_Z)
    return learner


def _ll_batch(k, reward, terminated, seed=0):
    g = np.random.default_rng(seed)
    spec = toy_spec()
    n = len(k)
    f = lambda *shape: torch.from_numpy(g.uniform(-0.5, 0.5, shape).astype(np.float32))  # noqa: E731
    return {"obs": f(n, spec.obs_dim), "z": f(n, NZ), "k": torch.tensor(k), "action": f(n, A),
            "reward": torch.tensor(reward), "next_obs": f(n, spec.obs_dim), "terminated": torch.tensor(terminated)}


K = [0, 3, 2, 3, 1]
R = [1.0, 0.5, 1.0, 2.0, 0.0]
TERM = [0.0, 0.0, 1.0, 1.0, 0.0]


def _expected(arrival_value):
    within = C_A - ALPHA_A * KL_A
    out = []
    for k, r, d in zip(K, R, TERM):
        nxt = arrival_value if k == H - 1 else within
        out.append(r + GAMMA * (1 - d) * nxt)
    return out


def test_ll_target_skill_critic_with_paper_regulariser():
    learner = _learner(qa_target="skill_critic", arrival_regulariser="hl")
    y, beta = learner.ll.target(_ll_batch(K, R, TERM), learner.hl)
    assert beta.tolist() == [k == H - 1 for k in K]
    assert y.tolist() == pytest.approx(_expected(C_Z - ALPHA_Z * KL_Z), rel=1e-5)


def test_ll_target_skill_critic_with_reference_regulariser():
    learner = _learner(qa_target="skill_critic", arrival_regulariser="ll")
    y, _ = learner.ll.target(_ll_batch(K, R, TERM), learner.hl)
    assert y.tolist() == pytest.approx(_expected(C_Z - ALPHA_A * KL_A), rel=1e-5)


def test_ll_target_independent_ablation_never_uses_qz():
    learner = _learner(qa_target="independent")
    y, beta = learner.ll.target(_ll_batch(K, R, TERM), None)
    assert not beta.any()
    within = C_A - ALPHA_A * KL_A
    assert y.tolist() == pytest.approx([r + GAMMA * (1 - d) * within for r, d in zip(R, TERM)], rel=1e-5)


def test_hl_target_on_a_hand_built_batch():
    learner = _learner()
    g = np.random.default_rng(1)
    n = 3
    batch = {"next_obs": torch.from_numpy(g.uniform(-0.5, 0.5, (n, 6)).astype(np.float32))}
    min_qz, kl_z, z = learner.hl.arrival_value(batch["next_obs"])
    assert min_qz.tolist() == pytest.approx([C_Z] * n) and kl_z.tolist() == pytest.approx([KL_Z] * n, rel=1e-5)
    assert z.shape == (n, NZ) and (z.abs() <= 2.0).all()  # squashed by z_bound = 2
    y = hl_q_target(torch.tensor([3.0, 0.0, 1.0]), torch.tensor([0.0, 0.0, 1.0]), GAMMA_Z, min_qz, learner.hl.alpha, kl_z)
    nxt = C_Z - ALPHA_Z * KL_Z
    assert y.tolist() == pytest.approx([3 + GAMMA_Z * nxt, GAMMA_Z * nxt, 1.0], rel=1e-5)


def test_truncation_bootstraps_and_termination_does_not():
    learner = _learner(qa_target="skill_critic")
    obs = np.zeros(6, np.float32)
    rows = []
    for truncated, terminated in ((True, False), (False, True)):
        asm = TransitionAssembler(H)
        ll, hl = asm.add_tick(obs, np.zeros(NZ, np.float32), 0, np.zeros(A, np.float32), 1.0, obs, terminated, truncated)
        assert hl is not None and hl.terminated == terminated
        rows.append(ll)
    batch = {name: torch.tensor(np.array([getattr(r, name) for r in rows])) for name in rows[0]._fields}
    batch["terminated"] = batch["terminated"].float()
    y, _ = learner.ll.target(batch, learner.hl)
    assert y.tolist() == pytest.approx([1 + GAMMA * (C_A - ALPHA_A * KL_A), 1.0], rel=1e-5)


def test_max_step_reward_clips_every_target_at_the_achievable_return():
    """max_step_reward (a diagnostic, off by default): no Bellman target exceeds the largest return."""
    from skill_critic_ros.core.algo import target_bounds
    from skill_critic_ros.core.targets import clip_target, return_bound

    assert return_bound(1.0, 0.99, 10) == pytest.approx(1000.0) and return_bound(2.0, 0.5) == pytest.approx(4.0)
    assert return_bound(1.0, 1.0) == math.inf
    y = torch.tensor([1.0, 5.0, -3.0])
    assert clip_target(y, 2.0).tolist() == [1.0, 2.0, -3.0] and clip_target(y, None) is y
    # tiny Q values (C_A = 3, C_Z = 7 from the constant target critics) against bounds of 0.2 per step:
    # Q^z <= H r / (1 - gamma_z) = 4, Q^a <= max(r / (1 - gamma), r + gamma * 4) = 3.8
    plain, clipped = _learner(), _learner(max_step_reward=0.2)
    bz, ba = target_bounds(clipped.cfg, H)
    assert (bz, ba) == (pytest.approx(4.0), pytest.approx(3.8))
    assert target_bounds(plain.cfg, H) == (None, None)
    batch = _ll_batch(K, R, TERM)
    y_plain, _ = plain.ll.target(batch, plain.hl)
    y_clip, _ = clipped.ll.target(batch, clipped.hl)
    assert max(y_plain.tolist()) > ba
    assert y_clip.tolist() == pytest.approx([min(v, ba) for v in y_plain.tolist()], rel=1e-5)
    g = np.random.default_rng(2)
    hl_batch = {"obs": torch.from_numpy(g.uniform(-0.5, 0.5, (8, 6)).astype(np.float32)),
                "z": torch.zeros(8, NZ), "reward": torch.full((8,), 3.0), "terminated": torch.zeros(8),
                "next_obs": torch.from_numpy(g.uniform(-0.5, 0.5, (8, 6)).astype(np.float32)),
                "length": torch.full((8,), H)}
    # 3 + 0.8 * (7 - 2 KL_z) > 4 unclipped; the clipped learner's critic regresses on exactly 4
    assert clipped.hl.update(hl_batch)["hl/target"] == pytest.approx(4.0)
    assert plain.hl.update(hl_batch)["hl/target"] == pytest.approx(3 + GAMMA_Z * (C_Z - ALPHA_Z * KL_Z), rel=1e-5)
    flat = Learner(tiny_cfg("sac", gamma=0.5, max_step_reward=1.0), toy_spec())
    assert flat.ll.target_max == pytest.approx(2.0)
