"""Bellman targets of Stage 2, one function per equation of the paper (Sec. III-B) -- ROS-free.

Everything here is a pure function of tensors, so each target can be checked on hand-built batches
(tests/test_stage2_targets.py). The networks are evaluated by the callers (hl.py, ll.py, reskill.py,
flat_sac.py) under ``torch.no_grad``.

Terminal masking uses ``terminated`` only: a time limit (truncation) is not an end of the MDP, so the
target bootstraps through it (NOTES defect 3). The replay never stores ``truncated``.

The low-level target (Alg. 2 lines 3-6) lives here and nowhere else:

* ``arrival_mask``: beta(s') = 1 exactly when the LL policy acted with k = H-1, i.e. the next step
  starts a new skill (paper Sec. III-B1: beta(s) = 1 iff k = 0 at s);
* ``qa_target_upon_arrival`` (eq. Qat) where beta(s') = 1: bootstrap from the HL critic Q^z;
* ``qa_target_within_skill`` (eq. Qatau) elsewhere: bootstrap from the LL critic Q^a at (s', z, k+1);
* ``qa_target`` picks per sample. With ``mode = "independent"`` (the paper's ablation) the within-skill
  target is used for every step; at k = H-1 the "next" LL state is then (s', z, 0) with the old skill,
  the only LL state available without Q^z (the reference code's behaviour for that ablation).

Temperatures: the displayed V^H (eq. spirl_bellman) and V^L (eq. ll_bellman) omit the temperature;
the objectives they solve (eq. HL obj, eq. LL obj) weight the KL by alpha_z / alpha_a, as eq. Qatau and
the SPiRL / Skill-Critic code do, so every target here subtracts alpha * KL (identical at alpha = 1).

Arrival regulariser: eq. Qat subtracts alpha_z * KL(pi_z(.|s') || p(.|s')), the regulariser of the
high-MDP value V^H at the state where the new skill is chosen (``"hl"``, the default). The reference
code subtracts alpha_a * KL_a at s' instead (``"ll"``); the caller computes either, see ll.py.
"""
from __future__ import annotations

import math

import torch

QA_TARGET_MODES = ("skill_critic", "independent")
ARRIVAL_REGULARISERS = ("hl", "ll")


def soft_bellman_target(
    reward: torch.Tensor, terminated: torch.Tensor, discount: float, next_value: torch.Tensor
) -> torch.Tensor:
    """y = r + discount * (1 - terminated) * V(s'): the common form of every target below."""
    return reward + discount * (1.0 - terminated) * next_value


# eq. spirl_bellman: T Q^H(s,z) = r~_H + gamma_z E[Q^H(s',z') - alpha_z KL(pi_z(.|s') || p(.|s'))]
def hl_q_target(
    reward_h: torch.Tensor,
    terminated: torch.Tensor,
    gamma_z: float,
    min_qz_next: torch.Tensor,
    alpha_z: torch.Tensor | float,
    kl_z_next: torch.Tensor,
) -> torch.Tensor:
    """High-MDP target; ``reward_h`` is the skill's summed reward, discounted once by gamma_z."""
    return soft_bellman_target(reward_h, terminated, gamma_z, min_qz_next - alpha_z * kl_z_next)


# eq. Qat: Q^a_{beta(s')=1}(s,z,a) = r + gamma E_{pi_z}[Q^z(s',z') - alpha_z KL_z(s')]
def qa_target_upon_arrival(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    min_qz_next: torch.Tensor,
    regulariser_next: torch.Tensor,
) -> torch.Tensor:
    """LL target when s' starts a new skill; ``regulariser_next`` = alpha_z*KL_z(s') (paper) or alpha_a*D_a(s')."""
    return soft_bellman_target(reward, terminated, gamma, min_qz_next - regulariser_next)


# eq. Qatau: Q^a(s,z,a) = r + gamma E_{pi_a}[Q^a(s',z,a') - alpha_a KL(pi_a(.|s',z) || p_a(.|s',z))]
def qa_target_within_skill(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    min_qa_next: torch.Tensor,
    alpha_a: torch.Tensor | float,
    divergence_a_next: torch.Tensor,
) -> torch.Tensor:
    """LL target inside a skill (also eq. ll_bellman); ``divergence_a_next`` = KL_a, or log pi for ll_prior=uniform."""
    return soft_bellman_target(reward, terminated, gamma, min_qa_next - alpha_a * divergence_a_next)


def arrival_mask(k: torch.Tensor, H: int, mode: str) -> torch.Tensor:
    """beta(s') per sample: True iff the acted k == H-1 and ``mode`` uses eq. Qat (Alg. 2 line 3)."""
    if mode not in QA_TARGET_MODES:
        raise ValueError(f"qa_target mode must be one of {QA_TARGET_MODES}, got {mode!r}")
    if mode == "independent":
        return torch.zeros_like(k, dtype=torch.bool)
    return k == H - 1


def qa_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    beta: torch.Tensor,
    within: tuple[torch.Tensor, torch.Tensor | float, torch.Tensor],
    arrival: tuple[torch.Tensor, torch.Tensor] | None,
) -> torch.Tensor:
    """The Q^a target of Alg. 2 lines 3-6, chosen per sample by beta(s').

    Args:
        reward, terminated: (B,).
        beta: (B,) bool from ``arrival_mask``.
        within: (min_qa_next (B,), alpha_a, divergence_a_next (B,)) for eq. Qatau, evaluated at
            (s', z, (k+1) mod H) for every sample (the beta = 1 entries are discarded).
        arrival: (min_qz_next (n,), regulariser_next (n,)) for eq. Qat, evaluated only on the
            n = beta.sum() samples with beta = 1, in the order of ``beta.nonzero()``; None if n = 0.
    """
    y = qa_target_within_skill(reward, terminated, gamma, *within)
    n_arrival = int(beta.sum())
    if n_arrival == 0:
        return y
    if arrival is None or arrival[0].shape[0] != n_arrival:
        raise ValueError(f"qa_target: {n_arrival} samples need the upon-arrival target, got {arrival and arrival[0].shape}")
    idx = beta.nonzero().squeeze(-1)
    y_arrival = qa_target_upon_arrival(reward[idx], terminated[idx], gamma, *arrival)
    return y.index_put((idx,), y_arrival)


# Not in the paper (the ``max_step_reward`` diagnostic): the largest discounted return of the MDP
def return_bound(max_step_reward: float, discount: float, steps_per_transition: int = 1) -> float:
    """sum_t discount^t * n * r_max = n r_max / (1 - discount): no return of transitions that each pay at
    most ``steps_per_transition`` env steps of ``max_step_reward`` can exceed it (inf for discount 1)."""
    return math.inf if discount >= 1.0 else steps_per_transition * max_step_reward / (1.0 - discount)


def clip_target(y: torch.Tensor, target_max: float | None) -> torch.Tensor:
    """min(y, target_max): a Bellman target above every achievable return is an overestimate (None: y)."""
    return y if target_max is None else y.clamp(max=target_max)


# SAC (Haarnoja et al. 2018): y = r + gamma E[min Q(s',a') - alpha log pi(a'|s')]
def sac_q_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    min_q_next: torch.Tensor,
    alpha: torch.Tensor | float,
    log_pi_next: torch.Tensor,
) -> torch.Tensor:
    """Entropy-regularised target of flat SAC and of the ReSkill residual critic."""
    return soft_bellman_target(reward, terminated, gamma, min_q_next - alpha * log_pi_next)
