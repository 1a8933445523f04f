"""Twin Q-networks, their losses, target networks and the joint SAC optimisation step (ROS-free).

``TwinQ`` holds the n (= 2) Q-networks of clipped double-Q learning (Fujimoto et al. 2018) that every
SAC in this project uses: Q^z (high level), Q^a (low level), the ReSkill residual critic and flat SAC.

Fusion, measured before choosing (benchmarks/bench_updates.py prints it; this 2-core AMD EPYC, one
thread, batch 256, two 256x256 ReLU MLPs on a 22-d input, forward + backward of the twin loss, ms, four
runs on the shared machine):
    separate nn.Linear stacks           3.9  4.2  3.6  4.3
    stacked weights + torch.baddbmm     3.6  4.3  4.5  5.0
    torch.func.stack_module_state+vmap  4.9  5.3  4.5  5.6
The update is bound by the 256x256 matrix products, which MKL runs as fast one by one as batched, so
the networks are evaluated one after the other. What does pay is removing work around them:

* the observation is normalised once and shared by both networks;
* the policy losses evaluate the critics with DETACHED parameters (``detach_params=True``): autograd
  then computes only dQ/d(action), not the critic weight gradients that SB3/CleanRL compute and throw
  away -- a quarter of the policy step's matrix products;
* one backward pass for critic, policy and temperature losses (``joint_step``), as in the original SAC
  (softlearning), where all three losses are built from the same pre-update parameters;
* Polyak averaging of all target parameters in one ``torch._foreach_lerp_`` call;
* fused Adam (``adam``) and in-place ReLUs (``use_inplace_activations``): elementwise passes over
  256x256 activations are memory-bound here (~0.1 ms each).
torch.compile of the twin critic loss was tried and does not pay here: 3.41 vs 3.44 ms per forward +
backward after a 28 s compilation.
"""
from __future__ import annotations

import copy
import math
from typing import Iterable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


class TwinQ(nn.Module):
    """n independent Q(s, extras) MLPs (ReLU) over [normalised obs, *extras]; forward -> (n, B).

    Args:
        obs_low, obs_high: bounds of the full observation; obs is mapped linearly to [-1, 1].
        extra_dim: width of the extra inputs (z, one_hot(k), action ...), concatenated after obs.
        hidden: hidden layer widths.
        n_q: number of Q-networks (2 for clipped double-Q).
        feature_idx: indices of the observation the networks read (order kept); None = all of it.
            The forward pass always takes the full observation.
    """

    def __init__(
        self,
        obs_low: np.ndarray,
        obs_high: np.ndarray,
        extra_dim: int,
        hidden: Sequence[int] = (256, 256),
        n_q: int = 2,
        feature_idx: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        low = torch.as_tensor(np.asarray(obs_low, np.float32))
        high = torch.as_tensor(np.asarray(obs_high, np.float32))
        self.obs_dim = int(low.numel())
        idx = None if feature_idx is None else [int(i) for i in feature_idx]
        if idx == list(range(self.obs_dim)):
            idx = None  # all of it: no selection (the state dict of a full-observation critic is unchanged)
        if idx is not None and (not idx or len(set(idx)) != len(idx) or any(i < 0 or i >= self.obs_dim for i in idx)):
            raise ValueError(f"TwinQ feature_idx {idx} must be distinct indices in [0, {self.obs_dim})")
        # a buffer (saved with the weights) when it selects, a plain None attribute when it does not
        self.register_buffer("_feature_idx", None if idx is None else torch.tensor(idx, dtype=torch.long))
        if idx is not None:
            low, high = low[self._feature_idx], high[self._feature_idx]
        half = (high - low) / 2
        self.register_buffer("_centre", (high + low) / 2)
        self.register_buffer("_half_range", torch.where(half > 0, half, torch.ones_like(half)))
        self.in_dim = int(low.numel()) + int(extra_dim)
        widths = [self.in_dim, *[int(h) for h in hidden], 1]
        self.nets = nn.ModuleList(
            nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:])) for _ in range(n_q)
        )

    @property
    def n_q(self) -> int:
        return len(self.nets)

    def inputs(self, obs: torch.Tensor, *extras: torch.Tensor) -> torch.Tensor:
        """[normalised obs[feature_idx], *extras] (B, in_dim), computed once for all n networks."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"TwinQ expects a {self.obs_dim}-d observation, got {obs.shape[-1]}")
        if self._feature_idx is not None:
            obs = obs.index_select(-1, self._feature_idx)
        x = torch.cat([(obs - self._centre) / self._half_range, *extras], dim=-1)
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"TwinQ expects {self.in_dim} input features, got {x.shape[-1]}")
        return x

    def forward(self, obs: torch.Tensor, *extras: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """Q-values (n_q, B). ``detach_params``: no gradient to the critic weights (policy losses)."""
        x = self.inputs(obs, *extras)
        outs = []
        for layers in self.nets:
            h = x
            last = len(layers) - 1
            for i, layer in enumerate(layers):
                w, b = layer.weight, layer.bias
                if detach_params:
                    w, b = w.detach(), b.detach()
                h = F.linear(h, w, b)
                if i < last:
                    h = F.relu(h, inplace=True)  # in place: one memory pass less per layer
            outs.append(h.squeeze(-1))
        return torch.stack(outs)

    def min_q(self, obs: torch.Tensor, *extras: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """min_i Q_i (B,): clipped double-Q estimate."""
        q = self(obs, *extras, detach_params=detach_params)
        return torch.minimum(q[0], q[1]) if self.n_q == 2 else q.min(0).values


def use_inplace_activations(module: nn.Module) -> nn.Module:
    """Switch every ReLU/LeakyReLU of ``module`` to in-place (autograd-safe after a Linear layer).

    Saves one pass over each hidden activation, which is memory-bound here (~0.1 ms per 256x256).
    """
    for m in module.modules():
        if isinstance(m, (nn.ReLU, nn.LeakyReLU)):
            m.inplace = True
    return module


def make_target(net: nn.Module) -> nn.Module:
    """A frozen copy of ``net`` to serve as its Polyak-averaged target network."""
    target = copy.deepcopy(net)
    target.requires_grad_(False)
    return target


@torch.no_grad()
def polyak_update_(target: nn.Module, source: nn.Module, tau: float) -> None:
    """phi_bar <- tau * phi + (1 - tau) * phi_bar for every parameter, in one fused call (Alg. 2 line 11)."""
    t_params = list(target.parameters())
    s_params = list(source.parameters())
    torch._foreach_lerp_(t_params, s_params, tau)


def twin_q_loss(q: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """sum_i 1/2 E[(Q_i(s, a) - y)^2]: the critic regression of Alg. 2 line 9, for each twin."""
    return 0.5 * (q - y.unsqueeze(0)).pow(2).mean(-1).sum()


def joint_step(loss: torch.Tensor, optimizers: Iterable[torch.optim.Optimizer]) -> None:
    """One backward pass for the summed critic/policy/temperature losses, then every optimiser steps.

    The losses touch disjoint parameter sets (targets are computed without grad, the policy loss sees
    detached critic weights, the temperature loss a detached divergence), so summing them and stepping
    each optimiser is the same as separate updates computed from the same pre-update parameters.
    """
    optimizers = list(optimizers)
    for opt in optimizers:
        opt.zero_grad(set_to_none=True)
    loss.backward()
    for opt in optimizers:
        opt.step()


def adam(params: Iterable[torch.nn.Parameter], lr: float) -> torch.optim.Adam:
    """Adam as used by every update here (SAC defaults: betas (0.9, 0.999), eps 1e-8).

    ``fused=True``: one kernel over all parameters; 3x faster than the default foreach Adam for the
    twin 256x256 critics on this CPU (0.15 vs 0.47 ms per step).
    """
    return torch.optim.Adam(list(params), lr=lr, fused=True)


class SoftActorCritic:
    """State shared by every SAC learner here: policy, twin critic + target, log-temperature, 3 Adams.

    Subclasses (hl.HighLevel, ll.LowLevel, reskill.ResidualLearner, flat_sac.FlatSAC) add their
    equations; frozen networks they own (priors, decoders) go in ``self.frozen`` so that checkpoints
    hold them too.
    """

    def __init__(
        self,
        policy: nn.Module,
        critic: TwinQ,
        generator: torch.Generator,
        *,
        tau: float,
        lr_actor: float,
        lr_critic: float,
        lr_alpha: float,
        alpha_init: float,
        target_max: float | None = None,
    ) -> None:
        """``target_max``: upper bound of this critic's Bellman targets (targets.clip_target); None = none."""
        if not alpha_init > 0:
            raise ValueError(f"initial temperature must be > 0, got {alpha_init}")
        self.policy = policy
        self.critic = critic
        self.critic_target = make_target(critic)
        self.log_alpha = torch.tensor(math.log(alpha_init), requires_grad=True)
        self.gen = generator
        self.tau = float(tau)
        self.opt_policy = adam(policy.parameters(), lr_actor)
        self.opt_critic = adam(critic.parameters(), lr_critic)
        self.opt_alpha = adam([self.log_alpha], lr_alpha)
        self.frozen: dict[str, nn.Module] = {}
        self.updates = 0
        self.target_max = None if target_max is None else float(target_max)

    @property
    def alpha(self) -> torch.Tensor:
        """exp(log alpha), detached: the temperature used by targets and policy losses."""
        return self.log_alpha.detach().exp()

    def optimise(self, critic_loss: torch.Tensor, policy_loss: torch.Tensor, alpha_loss: torch.Tensor,
                 critic_only: bool = False) -> None:
        """Joint step of critic, policy and temperature (only the critic if ``critic_only``: policy and
        temperature keep their values and optimiser states), then the Polyak update of the target critic."""
        if critic_only:
            joint_step(critic_loss, (self.opt_critic,))
        else:
            joint_step(critic_loss + policy_loss + alpha_loss, (self.opt_critic, self.opt_policy, self.opt_alpha))
        polyak_update_(self.critic_target, self.critic, self.tau)
        self.updates += 1

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "opt_policy": self.opt_policy.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "opt_alpha": self.opt_alpha.state_dict(),
            "frozen": {name: net.state_dict() for name, net in self.frozen.items()},
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.opt_policy.load_state_dict(state["opt_policy"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.opt_alpha.load_state_dict(state["opt_alpha"])
        if state["frozen"].keys() != self.frozen.keys():
            raise ValueError(f"frozen networks {sorted(state['frozen'])} do not match {sorted(self.frozen)}")
        for name, net in self.frozen.items():
            net.load_state_dict(state["frozen"][name])
        self.updates = int(state["updates"])
