"""Diagonal Gaussians, tanh squashing and the KL divergences of Stage 2 (ROS-free).

Conventions (docs/ARCHITECTURE.md, "Stage 1"):

* Every policy and prior is a diagonal Gaussian over a *pre-squash* variable: u for skills, the
  pre-tanh action for actions. The environment sees ``tanh`` of it (actions) or ``squash_z`` of it
  (skills).
* Both sides of every KL in this project share the same squashing bijection, so the KL between the
  squashed distributions equals the KL between the pre-squash Gaussians (change of variables: the
  Jacobian terms cancel inside the log-ratio). It is computed analytically -- exact and cheaper than
  the reference code's 10-sample Monte-Carlo estimate. ``tests/test_stage2_distributions.py`` checks
  the identity against a Monte-Carlo estimate on tanh-squashed samples.

Sampling always takes an explicit ``torch.Generator`` so that collection and updates are seeded and
resumable.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

# SAC's usual log-std range for *learned* heads; log_sigma_a = -3 (the action prior) lies well inside.
LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0

_LOG_2PI = math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


def diag_gaussian_kl(
    mu_p: torch.Tensor, log_std_p: torch.Tensor, mu_q: torch.Tensor, log_std_q: torch.Tensor
) -> torch.Tensor:
    """KL(N(mu_p, std_p) || N(mu_q, std_q)) of diagonal Gaussians, summed over the last dim.

    KL = sum_i [ log(std_q/std_p) + (std_p^2 + (mu_p - mu_q)^2) / (2 std_q^2) - 1/2 ].
    Any argument may broadcast (e.g. a scalar ``log_std_q`` for the fixed-variance action prior).
    """
    var_ratio = torch.exp(2.0 * (log_std_p - log_std_q))
    mahalanobis = ((mu_p - mu_q) * torch.exp(-log_std_q)).pow(2)
    return (0.5 * (var_ratio + mahalanobis - 1.0) - (log_std_p - log_std_q)).sum(-1)


def gaussian_log_prob(x: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(x; mu, std) of a diagonal Gaussian, summed over the last dim."""
    z = (x - mu) * torch.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * _LOG_2PI).sum(-1)


def tanh_log_det_jacobian(u: torch.Tensor) -> torch.Tensor:
    """sum_i log |d tanh(u_i) / d u_i| = sum_i log(1 - tanh(u_i)^2), in a numerically stable form."""
    return (2.0 * (_LOG_2 - u - F.softplus(-2.0 * u))).sum(-1)


def sample_gaussian(
    mu: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None
) -> torch.Tensor:
    """Reparameterised sample u = mu + std * eps, eps ~ N(0, I) drawn from ``generator``."""
    eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
    return mu + torch.exp(log_std) * eps


def tanh_gaussian_sample(
    mu: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised tanh-Gaussian sample: (a = tanh(u), log pi(a)) with the tanh correction.

    log pi(a) = log N(u; mu, std) - sum log(1 - tanh(u)^2)  (SAC, Haarnoja et al. 2018, App. C).
    """
    u = sample_gaussian(mu, log_std, generator)
    log_prob = gaussian_log_prob(u, mu, log_std) - tanh_log_det_jacobian(u)
    return torch.tanh(u), log_prob


def clamp_log_std(log_std: torch.Tensor) -> torch.Tensor:
    """Clamp a learned log-std head to [LOG_STD_MIN, LOG_STD_MAX] (keeps exp() finite)."""
    return log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
