"""Low level: the action policy pi_a and its SAC on the low-MDP (paper Sec. III-B4, Alg. 2) -- ROS-free.

The LL policy pi_a(a | s, z, k) is a tanh-Gaussian over pre-tanh actions. Initialisation (so that the
fine-tuning starts exactly at the Stage 1 skills, KL_a = 0):

* mean head = the Stage 1 decoder g(s, z, k), widened to read the full observation with zero weights
  on the new inputs (``FeatureMLP.widened``): same mean as the decoder at creation (``ll_policy_obs``:
  decoder keeps the decoder's own agent-centric inputs, as the reference code does);
* log-std head = a linear layer on the decoder's last hidden layer with zero weights and bias
  log_sigma_a: std = sigma_a, the action prior's fixed std.

The action prior N(g(s, z, k), sigma_a) uses a frozen copy of the decoder. Q^a(s, z, k, a) reads every
observation by default; ``ll_critic_obs`` selects a subset (the reference code's reads the state, position
and velocity, not the image).

LL transitions are (s, z, k, a, r, s', terminated) with the acted k (transitions.py). One update:
    target  (Alg. 2 lines 3-6)   targets.qa_target: eq. Qat where beta(s') = 1 (k == H-1), else eq. Qatau
    critic  (Alg. 2 line 9)      1/2 (Q^a_i(s, z, k, a) - y)^2
    policy  (eq. LL obj, line 8) alpha_a D_a(s, z, k) - min Q^a(s, z, k, a~pi_a)
    alpha_a (line 10)            dual descent towards E[D_a] = delta_a
    target network (line 11)     Polyak, tau
D_a = KL(pi_a || action prior) (analytic), or log pi_a for the ``uniform`` prior ablation (SAC entropy).
"""
from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

from skill_critic_ros.core.critics import SoftActorCritic, TwinQ, twin_q_loss, use_inplace_activations
from skill_critic_ros.core.distributions import clamp_log_std, tanh_gaussian_sample
from skill_critic_ros.core.nets import FeatureMLP
from skill_critic_ros.core.objectives import LL_PRIORS, ll_divergence, ll_policy_loss, temperature_loss
from skill_critic_ros.core.targets import ARRIVAL_REGULARISERS, QA_TARGET_MODES, arrival_mask, clip_target, qa_target

if TYPE_CHECKING:
    from skill_critic_ros.core.hl import HighLevel


def one_hot_k(k: torch.Tensor, H: int) -> torch.Tensor:
    """one_hot(k) as float32 (B, H): the time-in-skill input of decoder, LL policy and Q^a."""
    return F.one_hot(k.long(), H).to(torch.float32)


class LLPolicy(nn.Module):
    """pi_a(a | s, z, k): mean head = (widened) decoder, log-std head on its last hidden layer."""

    def __init__(self, decoder: FeatureMLP, H: int, log_sigma_a: float) -> None:
        super().__init__()
        self.net = decoder
        self.H = int(H)
        layers = list(decoder.mlp.net)
        if not isinstance(layers[-1], nn.Linear):
            raise ValueError("decoder MLP must end with a Linear layer")
        last = layers[-1]
        self.act_dim = last.out_features
        self.log_std_head = nn.Linear(last.in_features, self.act_dim)
        with torch.no_grad():
            self.log_std_head.weight.zero_()
            self.log_std_head.bias.fill_(float(log_sigma_a))

    @classmethod
    def from_decoder(cls, decoder: FeatureMLP, H: int, log_sigma_a: float, feature_idx=None) -> "LLPolicy":
        """A copy of the decoder (widened to ``feature_idx`` if given) with std = sigma_a."""
        net = copy.deepcopy(decoder) if feature_idx is None else decoder.widened(feature_idx)
        return cls(net, H, log_sigma_a)

    def forward(self, obs: torch.Tensor, z: torch.Tensor, k_onehot: torch.Tensor):
        """(pre-tanh mean, log_std), (B, A) each."""
        h = torch.cat([self.net.features(obs), z, k_onehot], dim=-1)
        *hidden, out = self.net.mlp.net  # iterating, not indexing, the Sequential (~7 us less per call)
        for layer in hidden:  # the decoder's hidden layers
            h = layer(h)
        return out(h), clamp_log_std(self.log_std_head(h))

    def sample(self, obs, z, k_onehot, generator, deterministic: bool = False):
        """(a, log pi(a), mean, log_std); a = tanh(mean) if deterministic (log pi then undefined: None)."""
        mean, log_std = self(obs, z, k_onehot)
        if deterministic:
            return torch.tanh(mean), None, mean, log_std
        a, log_pi = tanh_gaussian_sample(mean, log_std, generator)
        return a, log_pi, mean, log_std


class LowLevel(SoftActorCritic):
    """LL critic Q^a, its target, the temperature alpha_a and the LL update (module docstring).

    Args:
        policy: the LL policy (trained in place; the Agent holds the same object).
        decoder: the Stage 1 decoder (a frozen copy is the action prior's mean).
        H, nz: skill horizon and skill size.
        obs_low, obs_high: observation bounds (critic input normalisation).
        generator: torch.Generator for the update's samples (shared with the HL).
        gamma: LL discount.
        delta_a: target of E[D_a] for the dual descent on alpha_a (KL target, or -target entropy).
        log_sigma_a: action prior log-std.
        qa_target_mode: 'skill_critic' (eq. Qat at skill ends) or 'independent' (eq. Qatau everywhere).
        ll_prior: 'action_prior' (KL to N(g, sigma_a)) or 'uniform' (SAC entropy).
        arrival_regulariser: 'hl' (alpha_z KL_z(s'), eq. Qat) or 'll' (alpha_a D_a(s'), reference code).
        critic_obs_idx: the observation indices Q^a reads (None = all; ``ll_critic_obs``).
        tau, lr_*, alpha_init: as in SoftActorCritic.
    """

    def __init__(
        self,
        policy: LLPolicy,
        decoder: FeatureMLP,
        H: int,
        nz: int,
        obs_low,
        obs_high,
        generator: torch.Generator,
        *,
        gamma: float,
        delta_a: float,
        log_sigma_a: float,
        qa_target_mode: str,
        ll_prior: str,
        arrival_regulariser: str,
        critic_hidden=(256, 256),
        critic_obs_idx=None,
        **sac_kw,
    ) -> None:
        if qa_target_mode not in QA_TARGET_MODES:
            raise ValueError(f"qa_target must be one of {QA_TARGET_MODES}, got {qa_target_mode!r}")
        if ll_prior not in LL_PRIORS:
            raise ValueError(f"ll_prior must be one of {LL_PRIORS}, got {ll_prior!r}")
        if arrival_regulariser not in ARRIVAL_REGULARISERS:
            raise ValueError(f"arrival_regulariser must be one of {ARRIVAL_REGULARISERS}, got {arrival_regulariser!r}")
        self.H, self.nz, self.act_dim = int(H), int(nz), policy.act_dim
        critic = TwinQ(obs_low, obs_high, self.nz + self.H + self.act_dim, critic_hidden, feature_idx=critic_obs_idx)
        super().__init__(policy, critic, generator, **sac_kw)
        self.prior = use_inplace_activations(copy.deepcopy(decoder).requires_grad_(False))
        self.frozen["prior"] = self.prior
        self.gamma, self.delta_a, self.log_sigma_a = float(gamma), float(delta_a), float(log_sigma_a)
        self.qa_target_mode, self.ll_prior, self.arrival_regulariser = qa_target_mode, ll_prior, arrival_regulariser

    def prior_mean(self, obs: torch.Tensor, z: torch.Tensor, k_onehot: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.prior(obs, z, k_onehot)

    def divergence(self, obs, z, k_onehot, mean, log_std, log_pi) -> torch.Tensor:
        """D_a(s, z, k) per sample for the configured ll_prior (prior evaluated only when needed)."""
        prior_mean = self.prior_mean(obs, z, k_onehot) if self.ll_prior == "action_prior" else None
        return ll_divergence(self.ll_prior, mean, log_std, prior_mean, self.log_sigma_a, log_pi)

    @torch.no_grad()
    def target(self, batch: dict[str, torch.Tensor], hl: "HighLevel | None") -> tuple[torch.Tensor, torch.Tensor]:
        """(y, beta): the Q^a target of Alg. 2 lines 3-6 for a batch, and beta(s') per sample."""
        z, k, reward, next_obs, term = (batch[n] for n in ("z", "k", "reward", "next_obs", "terminated"))
        alpha_a = self.alpha
        # eq. Qatau at (s', z, k+1) for every sample (k = H-1 wraps to 0: used only by 'independent')
        oh_next = one_hot_k((k + 1) % self.H, self.H)
        a_next, logp_next, mean, log_std = self.policy.sample(next_obs, z, oh_next, self.gen)
        div_next = self.divergence(next_obs, z, oh_next, mean, log_std, logp_next)
        min_qa_next = self.critic_target.min_q(next_obs, z, oh_next, a_next)
        beta = arrival_mask(k, self.H, self.qa_target_mode)
        arrival = None
        if bool(beta.any()):
            if hl is None:
                raise ValueError("qa_target 'skill_critic' needs the high level (Q^z) for the upon-arrival target")
            s2 = next_obs[beta]
            min_qz_next, kl_z_next, z_new = hl.arrival_value(s2)
            if self.arrival_regulariser == "hl":  # paper, eq. Qat
                reg = hl.alpha * kl_z_next
            else:  # reference code: alpha_a D_a at the first step of the new skill, (s', z', k = 0)
                oh0 = one_hot_k(torch.zeros_like(k[beta]), self.H)
                _, logp0, mean0, log_std0 = self.policy.sample(s2, z_new, oh0, self.gen)
                reg = alpha_a * self.divergence(s2, z_new, oh0, mean0, log_std0, logp0)
            arrival = (min_qz_next, reg)
        y = clip_target(qa_target(reward, term, self.gamma, beta, (min_qa_next, alpha_a, div_next), arrival),
                        self.target_max)
        return y, beta

    def update(self, batch: dict[str, torch.Tensor], hl: "HighLevel | None", train_policy: bool = True
               ) -> dict[str, torch.Tensor]:
        """One LL gradient step (Alg. 2 lines 3-11) on a batch of LL transitions; detached metrics.

        ``train_policy=False`` steps the critic alone (lines 3-6, 9, 11): the ``ll_policy_delay_steps``
        diagnostic, in which pi_a and alpha_a stay as they are while Q^a fits its targets."""
        obs, z, k, action = batch["obs"], batch["z"], batch["k"], batch["action"]
        alpha = self.alpha
        y, beta = self.target(batch, hl)
        oh = one_hot_k(k, self.H)
        q = self.critic(obs, z, oh, action)
        critic_loss = twin_q_loss(q, y)

        a_pi, logp, mean, log_std = self.policy.sample(obs, z, oh, self.gen)
        div = self.divergence(obs, z, oh, mean, log_std, logp)
        policy_loss = ll_policy_loss(self.critic.min_q(obs, z, oh, a_pi, detach_params=True), alpha, div)
        alpha_loss = temperature_loss(self.log_alpha, div.detach(), self.delta_a)

        self.optimise(critic_loss, policy_loss, alpha_loss, critic_only=not train_policy)
        return {
            "ll/critic_loss": critic_loss.detach(),
            "ll/policy_loss": policy_loss.detach(),
            "ll/q": q.detach().mean(),
            "ll/target": y.mean(),
            "ll/kl" if self.ll_prior == "action_prior" else "ll/log_pi": div.detach().mean(),
            "ll/alpha": alpha,
            "ll/arrival_fraction": beta.float().mean(),
        }
