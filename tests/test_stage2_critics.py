"""Twin critics: detached-parameter evaluation, Polyak averaging, the twin loss."""
import numpy as np
import torch

from skill_critic_ros.core.critics import TwinQ, make_target, polyak_update_, twin_q_loss


def _critic():
    torch.manual_seed(0)
    return TwinQ(np.full(3, -2.0), np.full(3, 2.0), extra_dim=2, hidden=(16, 16))


def test_detached_parameters_give_action_gradients_but_no_critic_gradients():
    q = _critic()
    obs = torch.randn(8, 3)
    a1 = torch.randn(8, 2, requires_grad=True)
    a2 = a1.detach().clone().requires_grad_(True)
    q.min_q(obs, a1, detach_params=True).sum().backward()
    assert all(p.grad is None for p in q.parameters())
    q.min_q(obs, a2).sum().backward()
    assert all(p.grad is not None for p in q.parameters())
    torch.testing.assert_close(a1.grad, a2.grad)  # same dQ/da either way


def test_twin_outputs_are_independent_networks_and_min_is_clipped_double_q():
    q = _critic()
    obs, a = torch.randn(5, 3), torch.randn(5, 2)
    out = q(obs, a)
    assert out.shape == (2, 5) and not torch.equal(out[0], out[1])
    torch.testing.assert_close(q.min_q(obs, a), out.min(0).values)
    y = torch.zeros(5)
    torch.testing.assert_close(twin_q_loss(out, y), 0.5 * (out[0].pow(2).mean() + out[1].pow(2).mean()))


def test_polyak_update_moves_targets_by_tau():
    q = _critic()
    target = make_target(q)
    assert not any(p.requires_grad for p in target.parameters())
    with torch.no_grad():
        for p in q.parameters():
            p.add_(1.0)
    before = [p.clone() for p in target.parameters()]
    polyak_update_(target, q, 0.25)
    for b, t, s in zip(before, target.parameters(), q.parameters()):
        torch.testing.assert_close(t, 0.75 * b + 0.25 * s)
