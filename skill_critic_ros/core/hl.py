"""High level: the skill policy pi_z and its SAC on the high-MDP (paper Sec. III-B3; SPiRL) -- ROS-free.

The HL policy is a diagonal Gaussian over pre-squash skills u, z = squash_z(u). It starts as a copy of
the Stage 1 skill prior p(u|s), widened (``FeatureMLP.widened``) to read the full observation -- the
prior reads agent-centric features only, the task policy may use the position too -- with zero weights
on the new inputs, so pi_z = p exactly and KL_z = 0 at the start. The prior itself is a frozen copy.
What the policy and Q^z read is selectable (``hl_policy_obs``, ``hl_critic_obs``): the reference code's
policy reads only the prior's agent-centric input, its Q^z only the state (position and velocity).

HL transitions are (s_t, z_t, r~_H, s_t+len, terminated) (transitions.py); one update is:
    target  (eq. spirl_bellman)  y = r~_H + gamma_z (1 - d) [min Q^z_bar(s', z') - alpha_z KL_z(s')]
    critic  (twin, clipped)      1/2 (Q^z_i(s, z) - y)^2
    policy  (eq. HL obj)         alpha_z KL_z(s) - min Q^z(s, z~pi_z)
    alpha_z (dual descent)       towards E[KL_z] = delta_z
    target network               Polyak, tau
"""
from __future__ import annotations

import copy

import torch
from torch import nn

from skill_critic_ros.core.critics import SoftActorCritic, TwinQ, twin_q_loss, use_inplace_activations
from skill_critic_ros.core.distributions import clamp_log_std, diag_gaussian_kl, sample_gaussian
from skill_critic_ros.core.nets import FeatureMLP
from skill_critic_ros.core.objectives import hl_policy_loss, temperature_loss
from skill_critic_ros.core.targets import clip_target, hl_q_target


def squash_skill(u: torch.Tensor, z_bound: float | None) -> torch.Tensor:
    """z = z_bound * tanh(u / z_bound) (identity if z_bound is None): SkillModel.squash_z."""
    return u if z_bound is None else z_bound * torch.tanh(u / z_bound)


def gaussian_head(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Split a (B, 2n) network output into (mu, clamped log_std), exactly as SkillModel.prior_dist does."""
    mu, log_std = out.chunk(2, dim=-1)
    return mu, clamp_log_std(log_std)


class SkillPolicy(nn.Module):
    """pi_z(u | s) = N(mu(s), std(s)) over pre-squash skills; ``sample`` returns z = squash_z(u)."""

    def __init__(self, net: FeatureMLP, nz: int, z_bound: float | None) -> None:
        super().__init__()
        if net.out_dim != 2 * nz:
            raise ValueError(f"skill policy network must output 2*nz = {2 * nz} values, has {net.out_dim}")
        self.net = net
        self.nz = int(nz)
        self.z_bound = z_bound

    @classmethod
    def from_prior(cls, prior: FeatureMLP, nz: int, z_bound: float | None, feature_idx) -> "SkillPolicy":
        """Initialise from the Stage 1 skill prior, reading ``feature_idx`` (normally all observations)."""
        return cls(prior.widened(feature_idx), nz, z_bound)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return gaussian_head(self.net(obs))

    def squash(self, u: torch.Tensor) -> torch.Tensor:
        return squash_skill(u, self.z_bound)

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None, deterministic: bool = False):
        """(z, mu, log_std): z = squash(u), u ~ pi_z(.|s) reparameterised (the mean if deterministic)."""
        mu, log_std = self(obs)
        u = mu if deterministic else sample_gaussian(mu, log_std, generator)
        return self.squash(u), mu, log_std


class HighLevel(SoftActorCritic):
    """HL critic Q^z, its target, the temperature alpha_z and the HL update (module docstring).

    Args:
        policy: the HL policy (trained in place; the Agent holds the same object).
        prior: the Stage 1 skill prior network (a frozen copy is kept).
        obs_low, obs_high: observation bounds (critic input normalisation).
        generator: torch.Generator for the update's samples (shared with the other levels).
        gamma_z, delta_z: HL discount and KL target; tau, lr_*, alpha_init: as in SoftActorCritic.
        critic_obs_idx: the observation indices Q^z reads (None = all; ``hl_critic_obs``).
    """

    def __init__(
        self,
        policy: SkillPolicy,
        prior: FeatureMLP,
        obs_low,
        obs_high,
        generator: torch.Generator,
        *,
        gamma_z: float,
        delta_z: float,
        critic_hidden=(256, 256),
        critic_obs_idx=None,
        **sac_kw,
    ) -> None:
        critic = TwinQ(obs_low, obs_high, policy.nz, critic_hidden, feature_idx=critic_obs_idx)
        super().__init__(policy, critic, generator, **sac_kw)
        self.prior = use_inplace_activations(copy.deepcopy(prior).requires_grad_(False))
        self.frozen["prior"] = self.prior
        self.gamma_z, self.delta_z = float(gamma_z), float(delta_z)

    def prior_dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Skill prior p(u|s): (mu, log_std)."""
        with torch.no_grad():
            return gaussian_head(self.prior(obs))

    @torch.no_grad()
    def arrival_value(self, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """At states where a skill is chosen: (min Q^z_bar(s', z'), KL_z(s'), z'), z' ~ pi_z(.|s').

        Used by the HL target (eq. spirl_bellman) and by the LL target upon arrival (eq. Qat).
        """
        z_next, mu, log_std = self.policy.sample(next_obs, self.gen)
        kl_next = diag_gaussian_kl(mu, log_std, *self.prior_dist(next_obs))
        return self.critic_target.min_q(next_obs, z_next), kl_next, z_next

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One HL gradient step on a batch of HL transitions; returns detached metrics."""
        obs, z, reward, next_obs, term = (batch[n] for n in ("obs", "z", "reward", "next_obs", "terminated"))
        alpha = self.alpha
        min_qz_next, kl_next, _ = self.arrival_value(next_obs)
        y = clip_target(hl_q_target(reward, term, self.gamma_z, min_qz_next, alpha, kl_next), self.target_max)
        q = self.critic(obs, z)
        critic_loss = twin_q_loss(q, y)

        z_pi, mu, log_std = self.policy.sample(obs, self.gen)
        kl = diag_gaussian_kl(mu, log_std, *self.prior_dist(obs))
        policy_loss = hl_policy_loss(self.critic.min_q(obs, z_pi, detach_params=True), alpha, kl)
        alpha_loss = temperature_loss(self.log_alpha, kl.detach(), self.delta_z)
        self.optimise(critic_loss, policy_loss, alpha_loss)
        return {
            "hl/critic_loss": critic_loss.detach(),
            "hl/policy_loss": policy_loss.detach(),
            "hl/q": q.detach().mean(),
            "hl/target": y.mean(),
            "hl/kl": kl.detach().mean(),
            "hl/alpha": alpha,
        }
