"""Flat baselines: SAC on the raw action space, and BC+SAC (ROS-free).

SAC (Haarnoja et al. 2018, automatic temperature): tanh-Gaussian actor over [normalised obs], twin
critics Q(s, a), target entropy -|A| (``target_entropy_per_dim`` x |A|). BC+SAC first fits the actor's
mean to the demonstrations by behaviour cloning (objectives.behaviour_cloning_loss), then runs SAC.
These learners see no skills: their LL transitions carry an empty z and k = 0.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn

from skill_critic_ros.core.critics import SoftActorCritic, TwinQ, adam, twin_q_loss
from skill_critic_ros.core.distributions import clamp_log_std, tanh_gaussian_sample
from skill_critic_ros.core.nets import FeatureMLP
from skill_critic_ros.core.objectives import behaviour_cloning_loss, sac_policy_loss, temperature_loss
from skill_critic_ros.core.targets import clip_target, sac_q_target


class FlatActor(nn.Module):
    """pi(a | s): tanh-Gaussian MLP (ReLU) over all normalised observations."""

    def __init__(self, obs_low, obs_high, act_dim: int, hidden=(256, 256)) -> None:
        super().__init__()
        self.act_dim = int(act_dim)
        self.net = FeatureMLP(range(len(obs_low)), obs_low, obs_high, 0, 2 * act_dim, hidden, activation="relu")

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, clamp_log_std(log_std)

    def sample(self, obs, generator, deterministic: bool = False):
        """(a, log pi(a)); tanh(mean) if deterministic (log pi None)."""
        mean, log_std = self(obs)
        if deterministic:
            return torch.tanh(mean), None
        return tanh_gaussian_sample(mean, log_std, generator)


class FlatSAC(SoftActorCritic):
    """SAC with automatic temperature on (s, a, r, s', terminated) transitions."""

    def __init__(
        self,
        actor: FlatActor,
        obs_low,
        obs_high,
        generator: torch.Generator,
        *,
        gamma: float,
        target_entropy: float,
        critic_hidden=(256, 256),
        **sac_kw,
    ) -> None:
        super().__init__(actor, TwinQ(obs_low, obs_high, actor.act_dim, critic_hidden), generator, **sac_kw)
        self.gamma, self.target_entropy = float(gamma), float(target_entropy)
        self.lr_bc = float(sac_kw["lr_actor"])

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One SAC step; detached metrics."""
        obs, action, reward, next_obs, term = (
            batch[n] for n in ("obs", "action", "reward", "next_obs", "terminated")
        )
        alpha = self.alpha
        with torch.no_grad():
            a_next, logp_next = self.policy.sample(next_obs, self.gen)
            y = sac_q_target(reward, term, self.gamma, self.critic_target.min_q(next_obs, a_next), alpha, logp_next)
            y = clip_target(y, self.target_max)
        q = self.critic(obs, action)
        critic_loss = twin_q_loss(q, y)

        a_pi, logp = self.policy.sample(obs, self.gen)
        policy_loss = sac_policy_loss(self.critic.min_q(obs, a_pi, detach_params=True), alpha, logp)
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

    def behaviour_clone(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        steps: int,
        batch_size: int,
        rng: np.random.Generator,
        progress: Callable[[int, float], None] | None = None,
    ) -> float:
        """Fit the actor mean to demonstrations (BC+SAC); returns the final BC loss.

        A separate Adam is used so that the SAC optimiser state starts fresh afterwards.
        """
        obs_t = torch.as_tensor(np.asarray(observations, np.float32))
        act_t = torch.as_tensor(np.asarray(actions, np.float32))
        if obs_t.shape[0] != act_t.shape[0] or obs_t.shape[0] == 0:
            raise ValueError(f"BC needs matching, non-empty demonstrations: {tuple(obs_t.shape)} vs {tuple(act_t.shape)}")
        opt = adam(self.policy.parameters(), self.lr_bc)
        loss = torch.tensor(float("nan"))
        for i in range(int(steps)):
            idx = torch.from_numpy(rng.integers(0, obs_t.shape[0], size=batch_size))
            mean, _ = self.policy(obs_t[idx])
            loss = behaviour_cloning_loss(mean, act_t[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if progress is not None:
                progress(i + 1, float(loss.detach()))
        return float(loss.detach())
