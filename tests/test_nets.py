"""FeatureMLP: feature selection, normalisation to [-1, 1], and widened() copies."""
import numpy as np
import pytest
import torch

from skill_critic_ros.core.nets import MLP, FeatureMLP

D = 6
LOW = np.array([-10.0, -10.0, -5.0, -5.0, 0.0, 0.0], np.float32)
HIGH = np.array([10.0, 10.0, 5.0, 5.0, 4.0, 4.0], np.float32)


def _net(idx=(2, 3, 4, 5), extra=3, hidden=(16, 16), seed=0):
    torch.manual_seed(seed)
    return FeatureMLP(idx, LOW, HIGH, extra_dim=extra, out_dim=2, hidden=hidden)


def test_mlp_shapes_and_bad_sizes():
    m = MLP(5, 3, [8, 8], activation="relu")
    assert m(torch.zeros(7, 5)).shape == (7, 3)
    assert len([l for l in m.net if isinstance(l, torch.nn.Linear)]) == 3
    with pytest.raises(ValueError):
        MLP(5, 3, [0])
    with pytest.raises(ValueError, match="activation"):
        MLP(5, 3, [4], activation="swish42")


def test_features_select_and_normalise():
    net = _net()
    obs = torch.tensor([[3.0, -7.0, -5.0, 5.0, 2.0, 1.0]])
    f = net.features(obs)
    # pos (idx 0, 1) is not read; vel bounds +-5 -> [-1, 1]; ranges [0, 4] -> [-1, 1]
    torch.testing.assert_close(f, torch.tensor([[-1.0, 1.0, 0.0, -0.5]]))
    # position never influences the output: change it, same result
    z = torch.randn(1, 3)
    obs2 = obs.clone()
    obs2[0, :2] = torch.tensor([100.0, -42.0])
    torch.testing.assert_close(net(obs, z), net(obs2, z))
    assert "feature_idx" in dict(net.named_buffers())


def test_bad_inputs_are_refused():
    net = _net()
    with pytest.raises(ValueError, match="full observations"):
        net(torch.zeros(2, D - 1), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="input width"):
        net(torch.zeros(2, D), torch.zeros(2, 2))
    with pytest.raises(ValueError, match="out of range"):
        FeatureMLP([0, D], LOW, HIGH, 0, 1, [4])


def test_state_dict_round_trip_keeps_feature_idx():
    net = _net()
    other = _net(seed=1)
    other.load_state_dict(net.state_dict())
    x, z = torch.randn(4, D), torch.randn(4, 3)
    torch.testing.assert_close(other(x, z), net(x, z))


@pytest.mark.parametrize("new_idx", [[0, 1], [0, 1, 2, 3, 4, 5], [5, 1, 0]])
def test_widened_is_identical_at_creation(new_idx):
    net = _net()
    wide = net.widened(new_idx)
    # current features keep their columns; only the indices not read yet are appended, in the given order
    assert wide.feature_idx.tolist() == [2, 3, 4, 5] + [i for i in new_idx if i not in (2, 3, 4, 5)]
    assert wide.mlp.first_layer.in_features == 6 + 3
    x = torch.randn(64, D) * 5
    z = torch.randn(64, 3)
    torch.testing.assert_close(wide(x, z), net(x, z), rtol=0, atol=0)
    # the original is untouched (deep copy)
    assert net.feature_idx.tolist() == [2, 3, 4, 5]
    assert net.mlp.first_layer.in_features == 4 + 3


def test_widened_learns_from_new_features():
    """A target that depends only on position cannot be fit by the narrow net but is by the wide copy."""
    torch.manual_seed(0)
    net = FeatureMLP([2, 3], LOW, HIGH, extra_dim=0, out_dim=1, hidden=[32, 32])
    wide = net.widened([0])
    x = torch.zeros(256, D)
    x[:, 0] = torch.linspace(-10, 10, 256)
    x[:, 2:4] = torch.randn(256, 2)
    target = (x[:, :1] / 10.0) ** 2
    opt = torch.optim.Adam(wide.parameters(), lr=3e-3)
    loss0 = torch.mean((wide(x) - target) ** 2).item()
    for _ in range(300):
        loss = torch.mean((wide(x) - target) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert wide.mlp.first_layer.weight[:, 2].abs().sum() > 0  # the new column moved
    assert loss.item() < 0.1 * loss0


def test_set_obs_bounds_changes_only_through_read_features():
    net = _net()
    x, z = torch.randn(8, D), torch.randn(8, 3)
    before = net(x, z)
    low, high = LOW.copy(), HIGH.copy()
    low[:2], high[:2] = -100.0, 100.0  # position: not read
    net.set_obs_bounds(low, high)
    torch.testing.assert_close(net(x, z), before, rtol=0, atol=0)
    high[2] = 10.0  # vel_x: read -> different normalisation
    net.set_obs_bounds(low, high)
    assert not torch.allclose(net(x, z), before)
    with pytest.raises(ValueError):
        net.set_obs_bounds(high, low)
