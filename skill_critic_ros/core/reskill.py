"""ReSkill baseline (Rana et al. 2022): skill decoder + a residual policy trained by plain SAC -- ROS-free.

The HL is SPiRL's (hl.py). The LL action is
    a = clip(tanh(g(s, z, k)) + w * a_res, -1, 1),   a_res ~ pi_res(.|s, z, k) (tanh-Gaussian),
with the frozen Stage 1 decoder g and a fixed residual weight w (``reskill_residual_weight``). The
residual policy has its own twin critic Q_res(s, z, k, a) on the executed action and is trained by
standard entropy-regularised SAC on single-step transitions, independently of Q^z: its next LL state
is always (s', z, (k+1) mod H). The residual's output layer starts at zero, so at the start the mean
action equals the decoder's.
"""
from __future__ import annotations

import copy

import torch
from torch import nn

from skill_critic_ros.core.critics import SoftActorCritic, TwinQ, twin_q_loss, use_inplace_activations
from skill_critic_ros.core.distributions import clamp_log_std, tanh_gaussian_sample
from skill_critic_ros.core.ll import one_hot_k
from skill_critic_ros.core.nets import FeatureMLP
from skill_critic_ros.core.objectives import sac_policy_loss, temperature_loss
from skill_critic_ros.core.targets import clip_target, sac_q_target


def reskill_action(base_action: torch.Tensor, residual_action: torch.Tensor, weight: float) -> torch.Tensor:
    """a = clip(a_base + w * a_res, -1, 1): the executed ReSkill action."""
    return (base_action + weight * residual_action).clamp(-1.0, 1.0)


class ResidualPolicy(nn.Module):
    """pi_res(a_res | s, z, k): tanh-Gaussian MLP over [all obs, z, one_hot(k)], zero-initialised output."""

    def __init__(self, obs_low, obs_high, nz: int, H: int, act_dim: int, hidden=(256, 256)) -> None:
        super().__init__()
        self.H, self.act_dim = int(H), int(act_dim)
        obs_dim = len(obs_low)
        self.net = FeatureMLP(range(obs_dim), obs_low, obs_high, nz + H, 2 * act_dim, hidden, activation="relu")
        with torch.no_grad():
            self.net.mlp.last_layer.weight.zero_()
            self.net.mlp.last_layer.bias.zero_()

    def forward(self, obs, z, k_onehot):
        mean, log_std = self.net(obs, z, k_onehot).chunk(2, dim=-1)
        return mean, clamp_log_std(log_std)

    def sample(self, obs, z, k_onehot, generator, deterministic: bool = False):
        """(a_res, log pi(a_res)); the mean residual tanh(mean) if deterministic (log pi None)."""
        mean, log_std = self(obs, z, k_onehot)
        if deterministic:
            return torch.tanh(mean), None
        return tanh_gaussian_sample(mean, log_std, generator)


class ResidualLearner(SoftActorCritic):
    """The residual SAC of ReSkill (module docstring); ``decoder`` is kept as a frozen copy."""

    def __init__(
        self,
        residual: ResidualPolicy,
        decoder: FeatureMLP,
        nz: int,
        obs_low,
        obs_high,
        generator: torch.Generator,
        *,
        weight: float,
        gamma: float,
        target_entropy: float,
        critic_hidden=(256, 256),
        **sac_kw,
    ) -> None:
        self.H, self.act_dim, self.weight = residual.H, residual.act_dim, float(weight)
        critic = TwinQ(obs_low, obs_high, nz + self.H + self.act_dim, critic_hidden)
        super().__init__(residual, critic, generator, **sac_kw)
        self.decoder = use_inplace_activations(copy.deepcopy(decoder).requires_grad_(False))
        self.frozen["decoder"] = self.decoder
        self.gamma, self.target_entropy = float(gamma), float(target_entropy)

    def base_action(self, obs, z, k_onehot) -> torch.Tensor:
        """tanh(g(s, z, k)): the decoder's mean action."""
        with torch.no_grad():
            return torch.tanh(self.decoder(obs, z, k_onehot))

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One residual SAC step on a batch of LL transitions; detached metrics."""
        obs, z, k, action = batch["obs"], batch["z"], batch["k"], batch["action"]
        reward, next_obs, term = batch["reward"], batch["next_obs"], batch["terminated"]
        alpha = self.alpha
        with torch.no_grad():
            oh_next = one_hot_k((k + 1) % self.H, self.H)
            res_next, logp_next = self.policy.sample(next_obs, z, oh_next, self.gen)
            a_next = reskill_action(self.base_action(next_obs, z, oh_next), res_next, self.weight)
            min_q_next = self.critic_target.min_q(next_obs, z, oh_next, a_next)
            y = clip_target(sac_q_target(reward, term, self.gamma, min_q_next, alpha, logp_next), self.target_max)
        oh = one_hot_k(k, self.H)
        q = self.critic(obs, z, oh, action)
        critic_loss = twin_q_loss(q, y)

        res, logp = self.policy.sample(obs, z, oh, self.gen)
        a_pi = reskill_action(self.base_action(obs, z, oh), res, self.weight)
        policy_loss = sac_policy_loss(self.critic.min_q(obs, z, oh, a_pi, detach_params=True), alpha, logp)
        alpha_loss = temperature_loss(self.log_alpha, logp.detach(), -self.target_entropy)
        self.optimise(critic_loss, policy_loss, alpha_loss)
        return {
            "ll/critic_loss": critic_loss.detach(),
            "ll/policy_loss": policy_loss.detach(),
            "ll/q": q.detach().mean(),
            "ll/target": y.mean(),
            "ll/log_pi": logp.detach().mean(),
            "ll/alpha": alpha,
        }
