"""Analytic KL in pre-tanh space == KL of the tanh-squashed distributions (Monte Carlo check)."""
import math

import torch

from skill_critic_ros.core.distributions import (
    diag_gaussian_kl,
    gaussian_log_prob,
    tanh_gaussian_sample,
    tanh_log_det_jacobian,
)


def _squashed_log_prob(a, mu, log_std):
    """log density of a = tanh(u), u ~ N(mu, std), evaluated from the squashed sample a itself."""
    u = torch.atanh(a)
    return gaussian_log_prob(u, mu, log_std) - torch.log1p(-a.pow(2)).sum(-1)


def test_analytic_kl_matches_monte_carlo_kl_of_tanh_squashed_samples():
    g = torch.Generator().manual_seed(0)
    mu_p, log_std_p = torch.tensor([0.3, -0.5]), torch.tensor([-1.0, -0.7])
    mu_q, log_std_q = torch.tensor([0.1, -0.2]), torch.tensor([-0.8, -1.1])
    n = 200_000
    a, _ = tanh_gaussian_sample(mu_p.expand(n, 2), log_std_p.expand(n, 2), g)
    a = a.double().clamp(-1 + 1e-12, 1 - 1e-12)
    log_ratio = _squashed_log_prob(a, mu_p.double(), log_std_p.double()) - _squashed_log_prob(
        a, mu_q.double(), log_std_q.double()
    )
    mc, se = log_ratio.mean().item(), log_ratio.std().item() / math.sqrt(n)
    analytic = diag_gaussian_kl(mu_p, log_std_p, mu_q, log_std_q).item()
    assert analytic > 0.1
    assert abs(mc - analytic) < 4 * se + 1e-3, (mc, analytic, se)


def test_kl_is_zero_for_equal_gaussians_and_matches_torch():
    mu, ls = torch.randn(5, 3), torch.randn(5, 3) * 0.3
    assert torch.allclose(diag_gaussian_kl(mu, ls, mu, ls), torch.zeros(5), atol=1e-6)
    mu2, ls2 = torch.randn(5, 3), torch.randn(5, 3) * 0.3
    ref = torch.distributions.kl_divergence(
        torch.distributions.Normal(mu, ls.exp()), torch.distributions.Normal(mu2, ls2.exp())
    ).sum(-1)
    assert torch.allclose(diag_gaussian_kl(mu, ls, mu2, ls2), ref, atol=1e-5)


def test_tanh_gaussian_log_prob_matches_change_of_variables():
    g = torch.Generator().manual_seed(1)
    mu, ls = torch.randn(1000, 2), torch.randn(1000, 2) * 0.2 - 0.5
    a, logp = tanh_gaussian_sample(mu, ls, g)
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Independent(torch.distributions.Normal(mu.double(), ls.exp().double()), 1),
        [torch.distributions.TanhTransform()],
    ).log_prob(a.double().clamp(-1 + 1e-9, 1 - 1e-9))
    ok = a.abs() < 0.999  # away from the saturated tails where atanh(float32) loses precision
    ok = ok.all(-1)
    assert torch.allclose(logp.double()[ok], ref[ok], atol=2e-3)
    u = torch.linspace(-8, 8, 101, dtype=torch.float64)
    exact = torch.log1p(-torch.tanh(u).pow(2))  # float64 reference; the stable form stays exact in the tails
    assert torch.allclose(tanh_log_det_jacobian(u[:, None].float()).double(), exact, atol=1e-4)


def test_sampling_is_reproducible_with_a_generator():
    mu, ls = torch.zeros(4, 2), torch.zeros(4, 2)
    a1, _ = tanh_gaussian_sample(mu, ls, torch.Generator().manual_seed(5))
    a2, _ = tanh_gaussian_sample(mu, ls, torch.Generator().manual_seed(5))
    assert torch.equal(a1, a2)
