"""Stage 1 skill model: skill VAE, learned skill prior and action prior (paper Sec. III-A; ROS-free).

A *skill* is a window of H consecutive demonstration actions a_0..H-1. The model has three parts:

* encoder q(u | s_0..H-1, a_0..H-1): one LSTM layer over the window (actions, and by default the
  normalised agent-centric state features as the paper's q(z | s, a); ``encoder_uses_states=False``
  gives SPiRL's action-only encoder), its last output through a linear layer to the mean and log-std
  of a diagonal Gaussian (the skill posterior);
* decoder g(s, z, k): a state-conditioned FeatureMLP over [agent-centric features of s, z, one_hot(k)],
  k = steps since the skill started; it outputs a PRE-TANH action mean m, the action is tanh(m);
* skill prior p(u | s_0): a FeatureMLP on the first state of the window, diagonal Gaussian.

Latent convention (docs/ARCHITECTURE.md): every Gaussian over skills lives in the pre-squash space u;
the decoder consumes z = squash_z(u) = z_bound * tanh(u / z_bound). Because the squash is one bijection
shared by all of them, the analytic diagonal-Gaussian KL in u-space is the exact KL of the squashed
distributions too.

Design decisions (where the reference code is ambiguous or wrong):

* Action prior. Stage 2 regularises the low-level policy towards N(m, sigma_a) in pre-tanh space with
  the decoder mean m and ``sigma_a = exp(log_sigma_a)`` a fixed hyperparameter (paper Sec. III-A;
  default log sigma_a = -3, the paper's best value in its ablation). The decoder has NO log-std head.
  The reference decoder has one that is never trained but is later used as the base log-sigma of the
  LL policy; we do not copy that defect: the only action variance is the hyperparameter.
* Skill prior loss. The prior is trained against the DETACHED posterior so its gradient never shapes
  the encoder. Default: the analytic KL(q_detached || p) (``prior_loss = "kl"``). This is the exact
  expectation of the reference's NLL objective up to the posterior entropy, which does not depend on
  the prior: E_q[-log p(u)] = KL(q || p) + H(q). So it has the same minimiser as NLL-of-samples but no
  sampling noise, and it is mode-covering (the prior must put mass wherever posteriors do, which is
  what sampling skills from it needs). ``prior_loss = "nll"`` (NLL of the detached posterior sample)
  is kept for comparison with the reference.
* Reconstruction is 0.5 * squared error between tanh(m) and the demo action, i.e. in action space:
  demo actions may sit exactly on the +-1 bounds, where atanh would be infinite.
* Reductions follow the reference: every loss term is a mean over its elements (batch, time, action
  dims for reconstruction; batch and latent dims for the KL terms), so beta values carry over.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from skill_critic_ros.core.distributions import clamp_log_std, diag_gaussian_kl, gaussian_log_prob, sample_gaussian
from skill_critic_ros.core.io import CheckpointError, CheckpointMismatchError, atomic_torch_save, safe_torch_load
from skill_critic_ros.core.nets import FeatureMLP

CHECKPOINT_FORMAT = "skill_critic_ros.skills/1"
PRIOR_LOSSES = ("kl", "nll")


@dataclass
class SkillModelConfig:
    """Everything needed to rebuild a SkillModel (plain types only, so it can live in a checkpoint)."""

    obs_dim: int
    act_dim: int
    feature_idx: tuple[int, ...]  # observation indices the decoder and prior read (agent-centric)
    obs_low: tuple[float, ...]  # full observation bounds used for input normalisation
    obs_high: tuple[float, ...]
    obs_labels: tuple[str, ...] = ()
    H: int = 10
    nz: int = 10
    z_bound: float | None = 2.0  # None (or 0) disables the squash: z = u
    log_sigma_a: float = -3.0  # action prior N(m, exp(log_sigma_a)) in pre-tanh space
    encoder_hidden: int = 128
    encoder_uses_states: bool = True  # q(u | s, a) as the paper (SkiLD); False: actions only (SPiRL)
    decoder_hidden: tuple[int, ...] = (128,) * 5
    prior_hidden: tuple[int, ...] = (128,) * 6
    activation: str = "leaky_relu"
    leaky_slope: float = 0.2

    def __post_init__(self) -> None:
        self.feature_idx = tuple(int(i) for i in self.feature_idx)
        self.obs_low = tuple(float(x) for x in self.obs_low)
        self.obs_high = tuple(float(x) for x in self.obs_high)
        self.obs_labels = tuple(str(s) for s in self.obs_labels)
        self.decoder_hidden = tuple(int(h) for h in self.decoder_hidden)
        self.prior_hidden = tuple(int(h) for h in self.prior_hidden)
        if self.z_bound is not None and float(self.z_bound) <= 0.0:
            self.z_bound = None
        if self.z_bound is not None:
            self.z_bound = float(self.z_bound)
        if self.H < 1 or self.nz < 1 or self.obs_dim < 1 or self.act_dim < 1:
            raise ValueError(f"SkillModelConfig: H, nz, obs_dim, act_dim must be >= 1 ({self})")
        if len(self.obs_low) != self.obs_dim or len(self.obs_high) != self.obs_dim:
            raise ValueError("SkillModelConfig: obs_low/obs_high must have obs_dim entries")
        if self.obs_labels and len(self.obs_labels) != self.obs_dim:
            raise ValueError("SkillModelConfig: obs_labels must have obs_dim entries")

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SkillModelConfig":
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise CheckpointError(f"skill model config has unknown fields {unknown}")
        return cls(**dict(d))

    @classmethod
    def from_spec(cls, spec, features: str = "agent_centric", **kwargs) -> "SkillModelConfig":
        """Config for an EnvSpec; ``features`` = 'agent_centric' (default) or 'all' observations."""
        if features == "agent_centric":
            idx = spec.agent_centric_idx
            if not idx:
                raise ValueError(f"env spec '{spec.name}' declares no agent-centric features")
        elif features == "all":
            idx = tuple(range(spec.obs_dim))
        else:
            raise ValueError(f"features must be 'agent_centric' or 'all', got {features!r}")
        return cls(
            obs_dim=spec.obs_dim,
            act_dim=spec.act_dim,
            feature_idx=idx,
            obs_low=tuple(spec.obs_low.tolist()),
            obs_high=tuple(spec.obs_high.tolist()),
            obs_labels=tuple(spec.obs_labels),
            **kwargs,
        )


@dataclass
class SkillLossWeights:
    """Weights of the Stage 1 objective: recon_weight * L_rec + beta * KL(q || N(0,I)) + prior_weight * L_prior."""

    beta: float = 1e-2
    recon_weight: float = 1.0
    prior_weight: float = 1.0
    prior_loss: str = "kl"  # 'kl': KL(q_detached || p); 'nll': -log p(u_detached)

    def __post_init__(self) -> None:
        if self.prior_loss not in PRIOR_LOSSES:
            raise ValueError(f"prior_loss must be one of {PRIOR_LOSSES}, got {self.prior_loss!r}")


# ----------------------------------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------------------------------
def _split_mean_log_std(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mu, log_std = out.chunk(2, dim=-1)
    return mu, clamp_log_std(log_std)


def one_hot_k(k: torch.Tensor, H: int) -> torch.Tensor:
    """one_hot(k) as float32, k (B,) long in [0, H): the decoder's time-in-skill input."""
    k = torch.as_tensor(k, dtype=torch.long)
    if k.numel() and (int(k.min()) < 0 or int(k.max()) >= H):
        raise ValueError(f"skill time index k must lie in [0, {H}), got range [{int(k.min())}, {int(k.max())}]")
    return F.one_hot(k, H).to(torch.float32)


# ----------------------------------------------------------------------------------------------------
# Networks
# ----------------------------------------------------------------------------------------------------
class SkillEncoder(nn.Module):
    """q(u | a_0..H-1[, s_0..H-1]): LSTM over the window, last output -> Linear -> (mu, log_std)."""

    def __init__(self, cfg: SkillModelConfig) -> None:
        super().__init__()
        self.uses_states = bool(cfg.encoder_uses_states)
        in_dim = cfg.act_dim
        if self.uses_states:
            # the same [-1, 1] normalisation of the same features as the decoder, without an MLP on top
            self.register_buffer("feature_idx", torch.tensor(cfg.feature_idx, dtype=torch.long))
            self.register_buffer("_centre", torch.zeros(cfg.obs_dim))
            self.register_buffer("_half_range", torch.ones(cfg.obs_dim))
            self.set_obs_bounds(cfg.obs_low, cfg.obs_high)
            in_dim += len(cfg.feature_idx)
        self.lstm = nn.LSTM(in_dim, cfg.encoder_hidden, num_layers=1, batch_first=True)
        self.head = nn.Linear(cfg.encoder_hidden, 2 * cfg.nz)

    @torch.no_grad()
    def set_obs_bounds(self, obs_low, obs_high) -> None:
        if self.uses_states:
            low = torch.as_tensor(np.asarray(obs_low, np.float32))
            high = torch.as_tensor(np.asarray(obs_high, np.float32))
            half = (high - low) / 2
            self._centre.copy_((high + low) / 2)
            self._half_range.copy_(torch.where(half > 0, half, torch.ones_like(half)))

    def forward(self, actions: torch.Tensor, obs: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        x = actions
        if self.uses_states:
            if obs is None:
                raise ValueError("this encoder reads states: pass obs (B, H, D)")
            idx = self.feature_idx
            feats = (obs.index_select(-1, idx) - self._centre[idx]) / self._half_range[idx]
            x = torch.cat([actions, feats], dim=-1)
        out, _ = self.lstm(x)
        return _split_mean_log_std(self.head(out[:, -1]))


class SkillModel(nn.Module):
    """Skill encoder, decoder (action prior mean) and skill prior; see the module docstring."""

    def __init__(self, cfg: SkillModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        mlp_kw = dict(activation=cfg.activation, leaky_slope=cfg.leaky_slope)
        self.encoder = SkillEncoder(cfg)
        self.decoder = FeatureMLP(
            cfg.feature_idx, cfg.obs_low, cfg.obs_high, cfg.nz + cfg.H, cfg.act_dim, cfg.decoder_hidden, **mlp_kw
        )
        self.prior = FeatureMLP(cfg.feature_idx, cfg.obs_low, cfg.obs_high, 0, 2 * cfg.nz, cfg.prior_hidden, **mlp_kw)

    # -- the API used by Stage 2 ---------------------------------------------------------------------
    def rebase_obs_bounds(self, obs_low, obs_high) -> None:
        """Normalise observations with another env's bounds (see ``load_skill_checkpoint``).

        Only bounds of features the model does not read may differ (``check_spec_compatible``), so the
        model's outputs are unchanged; networks widened later normalise their new features correctly.
        """
        for net in (self.decoder, self.prior, self.encoder):
            net.set_obs_bounds(obs_low, obs_high)
        self.cfg.obs_low = tuple(float(x) for x in np.asarray(obs_low, np.float32))
        self.cfg.obs_high = tuple(float(x) for x in np.asarray(obs_high, np.float32))

    def squash_z(self, u: torch.Tensor) -> torch.Tensor:
        """z = z_bound * tanh(u / z_bound): bounded skills for the decoder; identity if z_bound is None."""
        b = self.cfg.z_bound
        return u if b is None else b * torch.tanh(u / b)

    def decode(self, obs: torch.Tensor, z: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """g(s, z, k): PRE-TANH action mean m (B, A); obs (B, D) full observation, z (B, nz), k (B,)."""
        return self.decoder(obs, z, one_hot_k(k, self.cfg.H).to(obs.device))

    def action_mean(self, obs: torch.Tensor, z: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """tanh(g(s, z, k)): the deterministic skill action in [-1, 1]."""
        return torch.tanh(self.decode(obs, z, k))

    def action_prior(self, obs: torch.Tensor, z: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Action prior N(m, sigma_a) in pre-tanh space (paper Sec. III-A): (m, log_sigma_a) each (B, A)."""
        m = self.decode(obs, z, k)
        return m, torch.full_like(m, self.cfg.log_sigma_a)

    def prior_dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Skill prior p(u | s): (mu, log_std) in u-space, (B, nz) each."""
        return _split_mean_log_std(self.prior(obs))

    def encode(self, actions: torch.Tensor, obs: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Skill posterior q(u | a_0..H-1[, s_0..H-1]): (mu, log_std), (B, nz) each."""
        return self.encoder(actions, obs)

    @torch.no_grad()
    def sample_prior_z(self, obs: torch.Tensor, generator: torch.Generator | None = None, deterministic: bool = False) -> torch.Tensor:
        """z = squash_z(u), u ~ p(u | s) (or its mean if deterministic)."""
        mu, log_std = self.prior_dist(obs)
        if deterministic:
            return self.squash_z(mu)
        return self.squash_z(sample_gaussian(mu, log_std, generator))

    # -- Stage 1 objective ---------------------------------------------------------------------------
    def decode_window(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Pre-tanh means for a whole window: obs (B, H, D), z (B, nz) -> m (B, H, A)."""
        B, H, D = obs.shape
        k = torch.arange(H, device=obs.device).repeat(B)
        z_rep = z.unsqueeze(1).expand(B, H, z.shape[-1]).reshape(B * H, -1)
        return self.decode(obs.reshape(B * H, D), z_rep, k).reshape(B, H, -1)

    def losses(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        weights: SkillLossWeights,
        generator: torch.Generator | None = None,
    ) -> dict[str, torch.Tensor]:
        """Stage 1 loss terms for windows obs (B, H, D), actions (B, H, A); 'total' is minimised.

        'vae' = recon_weight * rec + beta * kl is the VAE's own objective (the loss to watch on
        validation data); 'prior' trains only the prior and rises while the posterior becomes more
        informative, so 'total' is not monotone even when both parts improve.
        """
        if obs.shape[:2] != actions.shape[:2] or obs.shape[1] != self.cfg.H:
            raise ValueError(f"windows must be (B, {self.cfg.H}, .): obs {tuple(obs.shape)}, actions {tuple(actions.shape)}")
        mu_q, log_std_q = self.encode(actions, obs)
        u = sample_gaussian(mu_q, log_std_q, generator)  # reparameterised posterior sample
        m = self.decode_window(obs, self.squash_z(u))
        rec = reconstruction_loss(m, actions)
        kl = posterior_kl_to_unit(mu_q, log_std_q)
        mu_p, log_std_p = self.prior_dist(obs[:, 0])
        if weights.prior_loss == "kl":
            prior = prior_kl_loss(mu_q.detach(), log_std_q.detach(), mu_p, log_std_p)
        else:
            prior = prior_nll_loss(u.detach(), mu_p, log_std_p)
        vae = weights.recon_weight * rec + weights.beta * kl  # beta-VAE loss (encoder + decoder)
        total = vae + weights.prior_weight * prior
        return {"total": total, "vae": vae, "rec": rec, "kl": kl, "prior": prior,
                "posterior_std": log_std_q.exp().mean().detach()}


def reconstruction_loss(m: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """L_rec = 0.5 * mean (tanh(m) - a)^2 over batch, time and action dims (Sec. III-A term 1)."""
    return 0.5 * torch.mean((torch.tanh(m) - actions) ** 2)


def posterior_kl_to_unit(mu_q: torch.Tensor, log_std_q: torch.Tensor) -> torch.Tensor:
    """KL(q(u | a) || N(0, I)), mean over batch and latent dims (Sec. III-A term 2)."""
    zeros = torch.zeros_like(mu_q)
    return diag_gaussian_kl(mu_q, log_std_q, zeros, zeros).mean() / mu_q.shape[-1]


def prior_kl_loss(mu_q: torch.Tensor, log_std_q: torch.Tensor, mu_p: torch.Tensor, log_std_p: torch.Tensor) -> torch.Tensor:
    """KL(q_detached || p(u | s_0)), mean over batch and latent dims (Sec. III-A term 3). Pass detached q."""
    return diag_gaussian_kl(mu_q, log_std_q, mu_p, log_std_p).mean() / mu_q.shape[-1]


def prior_nll_loss(u: torch.Tensor, mu_p: torch.Tensor, log_std_p: torch.Tensor) -> torch.Tensor:
    """-log p(u_detached | s_0), mean over batch and latent dims (reference variant of term 3)."""
    return -gaussian_log_prob(u, mu_p, log_std_p).mean() / u.shape[-1]


# ----------------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------------
def save_skill_checkpoint(path, model: SkillModel, meta: Mapping[str, Any] | None = None):
    """Write {config, state dict, meta} atomically. ``meta`` must hold plain types only.

    Conventional meta keys (written by pretrain): dataset_fingerprint, env_spec (EnvSpec.to_dict()),
    dataset path, training summary. The obs labels are always stored (from the model config).
    """
    meta = dict(meta or {})
    meta.setdefault("obs_labels", list(model.cfg.obs_labels))
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": model.cfg.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "meta": meta,
    }
    return atomic_torch_save(payload, path)


def skill_weights_sha256(path) -> str:
    """SHA-256 over a Stage 1 checkpoint's model (its config and every tensor: name, dtype, shape, bytes).

    Not over the file: the file also holds the pretraining's meta (wall times among it), so a rebuild that
    gives the same model writes different bytes."""
    ck = safe_torch_load(path)
    h = hashlib.sha256(json.dumps(ck["config"], sort_keys=True).encode())
    for name in sorted(ck["state_dict"]):
        t = ck["state_dict"][name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def check_spec_compatible(cfg: SkillModelConfig, spec, source: str = "") -> None:
    """Raise CheckpointMismatchError naming every difference between the model's inputs and ``spec``."""
    where = "checkpoint"
    problems: list[str] = []
    ck_labels, env_labels = tuple(cfg.obs_labels), tuple(spec.obs_labels)
    if ck_labels != env_labels:
        missing = [lab for lab in ck_labels if lab not in env_labels]
        extra = [lab for lab in env_labels if lab not in ck_labels]
        msg = f"obs labels differ ({where} has {len(ck_labels)}, env '{spec.name}' has {len(env_labels)})"
        if missing:
            msg += f"; only in {where}: {missing}"
        if extra:
            msg += f"; only in env: {extra}"
        if not missing and not extra:
            moved = [f"{i}: {a!r} vs {b!r}" for i, (a, b) in enumerate(zip(ck_labels, env_labels)) if a != b]
            msg += f"; order differs at index {', '.join(moved[:5])}"
        problems.append(msg)
    if cfg.act_dim != spec.act_dim:
        problems.append(f"act_dim differs ({where} {cfg.act_dim}, env {spec.act_dim})")
    if not problems:  # bounds of the features the model reads fix its input normalisation
        bad = [
            spec.obs_labels[i]
            for i in cfg.feature_idx
            if abs(cfg.obs_low[i] - spec.obs_low[i]) > 1e-6 or abs(cfg.obs_high[i] - spec.obs_high[i]) > 1e-6
        ]
        if bad:
            problems.append(f"observation bounds (input normalisation) differ for the features it reads: {bad}")
    if problems:
        head = f"skill checkpoint {source} " if source else "skill checkpoint "
        raise CheckpointMismatchError(head + f"does not fit env '{spec.name}': " + "; ".join(problems))


def load_skill_checkpoint(path, spec=None) -> tuple[SkillModel, dict]:
    """Load (model in eval mode, meta dict).

    With ``spec`` (the env the model will run in): refuse with CheckpointMismatchError if the obs
    labels, the action size or the bounds of the features the model reads differ; then take the bounds
    of the features it does not read (the position, whose range depends on the maze size) from
    ``spec``, so that Stage 2 copies widened to read them normalise them for the target maze.
    """
    payload = safe_torch_load(path)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        fmt = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: not a skill checkpoint (format {fmt!r}, expected {CHECKPOINT_FORMAT!r})")
    cfg = SkillModelConfig.from_dict(payload["config"])
    if spec is not None:
        check_spec_compatible(cfg, spec, source=str(path))
    model = SkillModel(cfg)
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as e:
        raise CheckpointMismatchError(f"{path}: weights do not fit the stored config: {e}") from e
    if spec is not None:
        model.rebase_obs_bounds(spec.obs_low, spec.obs_high)
    model.eval()
    return model, dict(payload.get("meta", {}))
