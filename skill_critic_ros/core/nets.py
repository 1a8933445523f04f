"""Network building blocks shared by Stage 1 and Stage 2 (ROS-free, plain PyTorch).

``MLP`` is a plain multilayer perceptron. ``FeatureMLP`` is the network every policy, prior and critic
of this project is made of: it reads a chosen subset of the *full* observation vector (the indices are
a registered buffer, so they travel with the state dict), maps those features from the environment's
observation bounds to [-1, 1], appends extra inputs (a skill z, a one-hot time index k, an action ...)
and runs an MLP. Taking the full observation everywhere keeps call sites uniform: which features a
network sees is a property of the network, not of the caller.

``FeatureMLP.widened`` supports the Stage 2 trick of letting a policy see more of the state (e.g. the
agent position) than its prior did while starting *exactly* equal to it: the new input columns of the
first layer are zero, so the widened copy computes the same function until training moves them.
"""
from __future__ import annotations

import copy
from typing import Sequence

import numpy as np
import torch
from torch import nn

ACTIVATIONS = ("leaky_relu", "relu", "elu", "tanh")


def make_activation(name: str, leaky_slope: float = 0.2) -> nn.Module:
    """The activation module called ``name`` (one of ACTIVATIONS)."""
    if name == "leaky_relu":
        return nn.LeakyReLU(leaky_slope)
    if name == "relu":
        return nn.ReLU()
    if name == "elu":
        return nn.ELU()
    if name == "tanh":
        return nn.Tanh()
    raise ValueError(f"unknown activation {name!r}; allowed: {', '.join(ACTIVATIONS)}")


class MLP(nn.Module):
    """Linear -> act -> ... -> Linear. ``hidden`` = widths of the hidden layers (may be empty)."""

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden: Sequence[int],
        activation: str = "leaky_relu",
        leaky_slope: float = 0.2,
    ) -> None:
        super().__init__()
        if in_dim < 1 or out_dim < 1 or any(int(h) < 1 for h in hidden):
            raise ValueError(f"MLP sizes must be >= 1: in_dim={in_dim}, out_dim={out_dim}, hidden={list(hidden)}")
        self.in_dim, self.out_dim, self.hidden = int(in_dim), int(out_dim), [int(h) for h in hidden]
        self.activation = activation
        layers: list[nn.Module] = []
        widths = [self.in_dim, *self.hidden]
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), make_activation(activation, leaky_slope)]
        layers.append(nn.Linear(widths[-1], self.out_dim))
        self.net = nn.Sequential(*layers)

    @property
    def first_layer(self) -> nn.Linear:
        return self.net[0]

    @property
    def last_layer(self) -> nn.Linear:
        return self.net[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class FeatureMLP(nn.Module):
    """MLP over [normalised obs[feature_idx], *extra inputs].

    Args:
        feature_idx: indices into the full observation that this network reads (order kept).
        obs_low, obs_high: bounds of the FULL observation (D,); feature i is mapped linearly from
            [obs_low[i], obs_high[i]] to [-1, 1] (a zero-width bound leaves the feature centred, scale 1).
            Values outside the bounds are not clipped: the map stays linear.
        extra_dim: total width of the extra inputs concatenated after the features (0 for none).
        out_dim, hidden, activation, leaky_slope: as in ``MLP``.

    ``forward(obs, *extras)``: obs (B, D) full observation, extras (B, e_i) with sum(e_i) = extra_dim.
    """

    def __init__(
        self,
        feature_idx: Sequence[int],
        obs_low: np.ndarray | torch.Tensor | Sequence[float],
        obs_high: np.ndarray | torch.Tensor | Sequence[float],
        extra_dim: int,
        out_dim: int,
        hidden: Sequence[int],
        activation: str = "leaky_relu",
        leaky_slope: float = 0.2,
    ) -> None:
        super().__init__()
        low = torch.as_tensor(np.asarray(obs_low, dtype=np.float32))
        high = torch.as_tensor(np.asarray(obs_high, dtype=np.float32))
        if low.ndim != 1 or low.shape != high.shape:
            raise ValueError(f"obs_low/obs_high must be 1-D of equal length, got {tuple(low.shape)}, {tuple(high.shape)}")
        idx = torch.as_tensor(list(feature_idx), dtype=torch.long)
        if idx.ndim != 1 or (idx.numel() and (idx.min() < 0 or idx.max() >= low.numel())):
            raise ValueError(f"feature_idx {list(feature_idx)} out of range for obs_dim {low.numel()}")
        if len(set(idx.tolist())) != idx.numel():
            raise ValueError(f"feature_idx has duplicates: {idx.tolist()}")
        if idx.numel() + int(extra_dim) < 1:
            raise ValueError("FeatureMLP needs at least one input (features or extra inputs)")
        self.register_buffer("feature_idx", idx)
        self.register_buffer("obs_low", torch.zeros_like(low))
        self.register_buffer("obs_high", torch.zeros_like(high))
        self.register_buffer("_centre", torch.zeros_like(low))
        self.register_buffer("_half_range", torch.ones_like(low))
        self.set_obs_bounds(low, high)
        self.extra_dim = int(extra_dim)
        self.out_dim = int(out_dim)
        self.mlp = MLP(idx.numel() + self.extra_dim, out_dim, hidden, activation, leaky_slope)

    @torch.no_grad()
    def set_obs_bounds(self, obs_low, obs_high) -> None:
        """Replace the full-observation bounds used for normalisation (e.g. those of another maze).

        Changes the function only through the features this network reads; used to rebase a network on
        a target environment whose unread features (e.g. position) have other bounds.
        """
        low = torch.as_tensor(np.asarray(obs_low, dtype=np.float32)).to(self.obs_low.device)
        high = torch.as_tensor(np.asarray(obs_high, dtype=np.float32)).to(self.obs_low.device)
        if low.shape != self.obs_low.shape or high.shape != self.obs_low.shape:
            raise ValueError(f"obs bounds must have shape {tuple(self.obs_low.shape)}, got {tuple(low.shape)}, {tuple(high.shape)}")
        if not (torch.isfinite(low).all() and torch.isfinite(high).all()) or (high < low).any():
            raise ValueError("obs_low/obs_high must be finite with obs_low <= obs_high")
        half = (high - low) / 2
        self.obs_low.copy_(low)
        self.obs_high.copy_(high)
        self._centre.copy_((high + low) / 2)
        self._half_range.copy_(torch.where(half > 0, half, torch.ones_like(half)))

    @property
    def obs_dim(self) -> int:
        return int(self.obs_low.numel())

    @property
    def num_features(self) -> int:
        return int(self.feature_idx.numel())

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """Selected observation features mapped from the obs bounds to [-1, 1], (B, F)."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"FeatureMLP expects full observations of size {self.obs_dim}, got {tuple(obs.shape)}")
        # normalise, then select: per selected element the same float32 operations as selecting first,
        # without indexing the two bound buffers on every call (they dominated batch-1 inference here)
        return ((obs - self._centre) / self._half_range).index_select(-1, self.feature_idx)

    def forward(self, obs: torch.Tensor, *extras: torch.Tensor) -> torch.Tensor:
        parts = [self.features(obs), *extras]
        x = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        if x.shape[-1] != self.mlp.in_dim:
            raise ValueError(
                f"FeatureMLP input width {x.shape[-1]} != {self.mlp.in_dim} "
                f"({self.num_features} features + {self.extra_dim} extra)"
            )
        return self.mlp(x)

    @torch.no_grad()
    def widened(self, new_feature_idx: Sequence[int]) -> "FeatureMLP":
        """A deep copy that also reads ``new_feature_idx``, computing the identical function at creation.

        The copy reads the current features (same order) followed by every index of
        ``new_feature_idx`` not read yet, so passing either the full wanted set or only the additions
        works. First-layer weights of the added columns are zero; all other weights are copied, so the
        output is unchanged until training moves the new weights (they receive non-zero gradients).
        """
        old = self.feature_idx.tolist()
        add = [int(i) for i in new_feature_idx if int(i) not in old]
        if any(i < 0 or i >= self.obs_dim for i in add):
            raise ValueError(f"new_feature_idx {list(new_feature_idx)} out of range for obs_dim {self.obs_dim}")
        if len(set(add)) != len(add):
            raise ValueError(f"new_feature_idx has duplicates: {list(new_feature_idx)}")
        wide = copy.deepcopy(self)
        if not add:
            return wide
        f_old, n_add = len(old), len(add)
        layer = self.mlp.first_layer
        new_layer = nn.Linear(layer.in_features + n_add, layer.out_features).to(
            device=layer.weight.device, dtype=layer.weight.dtype
        )
        w = torch.zeros_like(new_layer.weight)
        w[:, :f_old] = layer.weight[:, :f_old]  # current features
        w[:, f_old + n_add :] = layer.weight[:, f_old:]  # extra inputs keep their trailing position
        new_layer.weight.copy_(w)
        new_layer.bias.copy_(layer.bias)
        wide.mlp.net[0] = new_layer
        wide.mlp.in_dim = new_layer.in_features
        wide.feature_idx = torch.as_tensor(old + add, dtype=torch.long, device=self.feature_idx.device)
        return wide
