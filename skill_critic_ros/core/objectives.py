"""Policy, temperature and divergence terms of Stage 2, one function per equation (ROS-free).

The Bellman targets are in targets.py; these are the quantities the policies and temperatures
descend. All return scalars (means over the batch) except the divergences, which are per sample (B,).
"""
from __future__ import annotations

import torch

from skill_critic_ros.core.distributions import diag_gaussian_kl

LL_PRIORS = ("action_prior", "uniform")


# eq. HL obj: max E[ Q^z(s, z) - alpha_z KL(pi_z(.|s) || p(.|s)) ], z ~ pi_z (reparameterised)
def hl_policy_loss(min_qz: torch.Tensor, alpha_z: torch.Tensor, kl_z: torch.Tensor) -> torch.Tensor:
    """Loss of the HL policy (SPiRL): alpha_z * KL_z - min Q^z, averaged over the batch."""
    return (alpha_z * kl_z - min_qz).mean()


# eq. LL obj: max E[ Q^a(s, z, a) - alpha_a KL(pi_a(.|s,z) || p_a(.|s,z)) ], a ~ pi_a (Alg. 2 line 8)
def ll_policy_loss(min_qa: torch.Tensor, alpha_a: torch.Tensor, divergence_a: torch.Tensor) -> torch.Tensor:
    """Loss of the LL policy: alpha_a * D_a - min Q^a, averaged over the batch."""
    return (alpha_a * divergence_a - min_qa).mean()


# SAC: max E[ Q(s, a) - alpha log pi(a|s) ]
def sac_policy_loss(min_q: torch.Tensor, alpha: torch.Tensor, log_pi: torch.Tensor) -> torch.Tensor:
    """Loss of an entropy-regularised SAC actor (flat SAC, ReSkill residual)."""
    return (alpha * log_pi - min_q).mean()


# Alg. 2 line 10 (dual gradient descent): alpha <- alpha - lambda * d/d(log alpha)[-log alpha (D - delta)]
def temperature_loss(log_alpha: torch.Tensor, divergence: torch.Tensor, target: float) -> torch.Tensor:
    """Dual loss of a temperature: descending it raises alpha while E[D] > target, lowers it below.

    ``divergence`` must be detached. For KL-regularised policies D = KL and target = delta; for
    entropy-regularised ones D = log pi and target = -target_entropy (standard SAC).
    """
    return -(log_alpha * (divergence.mean() - target))


def action_prior_kl(
    mean: torch.Tensor, log_std: torch.Tensor, prior_mean: torch.Tensor, log_sigma_a: float
) -> torch.Tensor:
    """KL(pi_a(.|s,z,k) || N(g(s,z,k), sigma_a)) in pre-tanh space, analytic and exact (shared tanh), (B,)."""
    return diag_gaussian_kl(mean, log_std, prior_mean, torch.full_like(prior_mean, log_sigma_a))


def ll_divergence(
    ll_prior: str,
    mean: torch.Tensor,
    log_std: torch.Tensor,
    prior_mean: torch.Tensor | None,
    log_sigma_a: float,
    log_pi: torch.Tensor | None,
) -> torch.Tensor:
    """D_a per sample: KL to the action prior (Skill-Critic) or log pi(a|s) (``uniform``: SAC entropy).

    With a uniform prior on the action box, KL(pi || U) = E[log pi] + const, so the regulariser becomes
    SAC's entropy term; the constant is dropped (it only shifts the temperature's target).
    """
    if ll_prior == "action_prior":
        assert prior_mean is not None
        return action_prior_kl(mean, log_std, prior_mean, log_sigma_a)
    if ll_prior == "uniform":
        assert log_pi is not None
        return log_pi
    raise ValueError(f"ll_prior must be one of {LL_PRIORS}, got {ll_prior!r}")


def behaviour_cloning_loss(mean: torch.Tensor, demo_actions: torch.Tensor) -> torch.Tensor:
    """BC for the BC+SAC baseline: 1/2 E[(tanh(m(s)) - a_demo)^2] in action space.

    Squared error in action space, like Stage 1's reconstruction: demonstration actions may lie on the
    +-1 bounds, where a tanh-Gaussian log-likelihood (atanh) is infinite.
    """
    return 0.5 * (torch.tanh(mean) - demo_actions).pow(2).sum(-1).mean()
