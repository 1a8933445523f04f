"""Stage 2 API: ``AlgoConfig``, ``Agent`` (policies) and ``Learner`` (updates) for every algorithm.

One core serves five algorithms, selected by ``algo``:

=============  ==========================================  =========================================
algo           high level (skills)                         low level (actions)
=============  ==========================================  =========================================
skill_critic   SAC on the high-MDP, KL to the skill prior  SAC on the low-MDP, KL to the action prior,
                                                           Q^a target from Q^z at skill ends (eq. Qat);
                                                           frozen at the decoder mean during warm-up
spirl          same                                        the frozen decoder mean
reskill        same                                        decoder mean + w * residual SAC policy
sac            --                                          flat SAC on the raw actions
bc_sac         --                                          flat SAC, actor first behaviour-cloned
=============  ==========================================  =========================================

``Agent`` holds only the policies (cheap to build from weights): the skill_selector and ll_policy
nodes use it. ``Learner`` owns an Agent plus critics, optimisers and replay buffers: the in-process
runner and the trainer node call the same ``add`` / ``updates_due`` / ``update`` methods.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import torch

from skill_critic_ros.config import Param, resolve
from skill_critic_ros.core.critics import use_inplace_activations
from skill_critic_ros.core.distributions import sample_gaussian
from skill_critic_ros.core.flat_sac import FlatActor, FlatSAC
from skill_critic_ros.core.hl import HighLevel, SkillPolicy
from skill_critic_ros.core.io import CheckpointMismatchError
from skill_critic_ros.core.ll import LLPolicy, LowLevel, one_hot_k
from skill_critic_ros.core.objectives import LL_PRIORS
from skill_critic_ros.core.replay import Field, ReplayBuffer
from skill_critic_ros.core.reskill import ResidualLearner, ResidualPolicy, reskill_action
from skill_critic_ros.core.targets import ARRIVAL_REGULARISERS, QA_TARGET_MODES, return_bound
from skill_critic_ros.core.transitions import HLTransition, LLTransition, TransitionAssembler

ALGOS = ("skill_critic", "spirl", "reskill", "sac", "bc_sac")
HL_POLICY_OBS = ("all", "prior")
LL_POLICY_OBS = ("all", "decoder")
HIERARCHICAL = ("skill_critic", "spirl", "reskill")
LEARNER_FORMAT = "skill_critic_ros.learner/1"
NODE = "trainer"

_BIG = 2**31 - 1

# Schema of the trainer's parameters (defaults: params/trainer.yaml). The in-process runner, its CLI and
# the trainer node all resolve this schema, so they agree on names, ranges and defaults.
TRAINER_SCHEMA: tuple[Param, ...] = (
    # --- what to train -----------------------------------------------------------------------------
    Param("task", str, "registered task name or layout .txt path (sim_bridge.make_env)"),
    Param("algo", str, "algorithm", choices=ALGOS),
    Param("seed", int, "seed of networks, sampling, replay and environment resets", 0, _BIG),
    Param("skill_checkpoint", str, "Stage 1 checkpoint (skills.pt); unused by sac/bc_sac"),
    Param("dataset", str, "demonstrations for bc_sac (sim_bridge.dataset HDF5)"),
    Param("max_episode_steps", int, "episode time limit; 0 = the task's own (2000 for the mazes)", 0, _BIG),
    # --- schedule ----------------------------------------------------------------------------------
    Param("total_steps", int, "environment steps to train for", 1, 10**10),
    Param("hl_warmup_steps", int, "N_HL-warm-up: env steps with the LL frozen at the decoder mean (skill_critic, reskill)", 0, 10**10),
    Param("ll_policy_delay_steps", int, "skill_critic: env steps after the warm-up in which only Q^a learns (LL policy and alpha_a held); 0 = Alg. 1", 0, 10**10),
    Param("learning_starts", int, "env steps collected before the first gradient update", 0, 10**10),
    Param("hl_updates_per_skill", float, "HL gradient updates per H env steps", 0.0, 1000.0),
    Param("ll_updates_per_step", float, "LL (or flat SAC) gradient updates per env step", 0.0, 1000.0),
    Param("policy_sync_interval", int, "env steps between copies of the learner's weights into the acting policies", 1, 10**9),
    Param("batch_size_hl", int, "HL batch size", 1, 65536),
    Param("batch_size_ll", int, "LL / flat SAC batch size", 1, 65536),
    Param("replay_size_hl", int, "HL replay capacity (transitions)", 1, 10**8),
    Param("replay_size_ll", int, "LL / flat replay capacity (transitions)", 1, 10**8),
    # --- optimisation ------------------------------------------------------------------------------
    Param("lr_actor", float, "Adam learning rate of the policies", 1e-7, 1.0),
    Param("lr_critic", float, "Adam learning rate of the critics", 1e-7, 1.0),
    Param("lr_alpha", float, "Adam learning rate of the log-temperatures", 1e-7, 1.0),
    Param("gamma", float, "LL (and flat) discount per env step", 0.0, 1.0),
    Param("gamma_z", float, "HL discount per skill (H env steps)", 0.0, 1.0),
    Param("tau", float, "Polyak factor of the target critics", 0.0, 1.0),
    Param("critic_hidden", list, "hidden widths of every critic"),
    Param("actor_hidden", list, "hidden widths of the flat SAC actor and the ReSkill residual"),
    # --- regularisation and ablations --------------------------------------------------------------
    Param("alpha_z_init", float, "initial HL temperature alpha_z", 1e-8, 1e6),
    Param("alpha_a_init", float, "initial LL (and flat SAC) temperature alpha_a", 1e-8, 1e6),
    Param("delta_z", float, "target KL(pi_z || skill prior) of the dual descent on alpha_z", 0.0, 1e6),
    Param("delta_a", float, "target KL(pi_a || action prior) of the dual descent on alpha_a", 0.0, 1e6),
    Param("log_sigma_a", float, "log std of the action prior N(g(s,z,k), sigma_a), pre-tanh", -10.0, 2.0),
    Param("qa_target", str, "Q^a target: eq. Qat at skill ends (skill_critic) or eq. Qatau everywhere", choices=QA_TARGET_MODES),
    Param("ll_prior", str, "LL regulariser: KL to the action prior, or entropy (uniform prior)", choices=LL_PRIORS),
    Param("arrival_regulariser", str, "eq. Qat regulariser: alpha_z*KL_z (hl, paper) or alpha_a*KL_a (ll, reference code)", choices=ARRIVAL_REGULARISERS),
    Param("hl_policy_obs", str, "what the HL policy reads: all observations (the skill prior widened with zero weights on the rest) or only the skill prior's own inputs (prior: the reference code, agent-centric)", choices=HL_POLICY_OBS),
    Param("hl_critic_obs", str, "what Q^z reads: 'all', 'agent_centric' or comma-separated observation labels (the reference code: pos_x,pos_y,vel_x,vel_y)"),
    Param("ll_policy_obs", str, "what the skill_critic LL policy reads: all observations (the decoder widened with zero weights on the rest) or only the decoder's own inputs (decoder: the reference code, agent-centric)", choices=LL_POLICY_OBS),
    Param("ll_critic_obs", str, "what the skill_critic Q^a reads besides z, k and a: 'all', 'agent_centric' or comma-separated observation labels (the reference code: pos_x,pos_y,vel_x,vel_y)"),
    Param("max_step_reward", float, "largest reward of one env step; > 0 clips every Bellman target at the largest return it allows (a diagnostic against critic overestimation, not in the paper); 0 = off", 0.0, 1e9),
    Param("target_entropy_per_dim", float, "SAC target entropy per action dim (sac, bc_sac, reskill, ll_prior=uniform)", -100.0, 100.0),
    Param("reskill_residual_weight", float, "ReSkill: a = clip(decoder + w * residual)", 0.0, 2.0),
    Param("bc_steps", int, "bc_sac: behaviour-cloning gradient steps before SAC", 0, 10**9),
    # --- evaluation, logging, checkpoints (runner and trainer node) --------------------------------
    Param("run_dir", str, "output directory; {task}, {algo}, {seed} are substituted"),
    Param("resume", bool, "continue from <run_dir>/checkpoint.pt if it exists"),
    Param("eval_interval", int, "env steps between evaluations (0 = only at the end)", 0, 10**10),
    Param("eval_episodes", int, "deterministic evaluation episodes per evaluation", 0, 10000),
    Param("checkpoint_interval", int, "env steps between checkpoints (0 = only at the end)", 0, 10**10),
    Param("checkpoint_replay", bool, "store the replay buffers in checkpoints (exact resume)"),
    Param("warmup_checkpoint", bool, "skill_critic: also keep <run_dir>/checkpoint_warmup.pt, written when the HL warm-up ends (a fork point: train_main --fork-from)"),
    Param("log_interval", int, "env steps between training-metric log rows", 1, 10**10),
    Param("progress_interval_s", float, "seconds between progress lines (0 = none)", 0.0, 1e6),
    Param("tensorboard", bool, "write TensorBoard event files next to metrics.csv"),
    Param("num_threads", int, "torch CPU threads", 1, 256),
    Param("join_timeout", float, "trainer node: seconds to wait for the pieces of a tick before dropping it", 0.001, 3600.0),
    Param("metrics_period", float, "trainer node: seconds between counter messages on 'metrics'; 0 = none", 0.0, 3600.0),
)


# Parameters added after checkpoints were first written, with the value that reproduces how those older
# runs behaved: a saved config without them means that value (AlgoConfig.saved_config).
ADDED_PARAMS: dict[str, Any] = {"ll_policy_delay_steps": 0, "warmup_checkpoint": False, "max_step_reward": 0.0,
                                "hl_policy_obs": "all", "hl_critic_obs": "all", "ll_policy_obs": "all",
                                "ll_critic_obs": "all"}


@dataclass
class AlgoConfig:
    """Typed view of the trainer parameters (names, ranges and meaning: TRAINER_SCHEMA).

    No defaults here: params/trainer.yaml is the single source of defaults (``AlgoConfig.resolve``).
    """

    task: str
    algo: str
    seed: int
    skill_checkpoint: str
    dataset: str
    max_episode_steps: int
    total_steps: int
    hl_warmup_steps: int
    ll_policy_delay_steps: int
    learning_starts: int
    hl_updates_per_skill: float
    ll_updates_per_step: float
    policy_sync_interval: int
    batch_size_hl: int
    batch_size_ll: int
    replay_size_hl: int
    replay_size_ll: int
    lr_actor: float
    lr_critic: float
    lr_alpha: float
    gamma: float
    gamma_z: float
    tau: float
    critic_hidden: list
    actor_hidden: list
    alpha_z_init: float
    alpha_a_init: float
    delta_z: float
    delta_a: float
    log_sigma_a: float
    qa_target: str
    ll_prior: str
    arrival_regulariser: str
    hl_policy_obs: str
    hl_critic_obs: str
    ll_policy_obs: str
    ll_critic_obs: str
    max_step_reward: float
    target_entropy_per_dim: float
    reskill_residual_weight: float
    bc_steps: int
    run_dir: str
    resume: bool
    eval_interval: int
    eval_episodes: int
    checkpoint_interval: int
    checkpoint_replay: bool
    warmup_checkpoint: bool
    log_interval: int
    progress_interval_s: float
    tensorboard: bool
    num_threads: int
    join_timeout: float
    metrics_period: float

    def __post_init__(self) -> None:
        for name in ("critic_hidden", "actor_hidden"):
            widths = getattr(self, name)
            if not widths or any(not isinstance(w, int) or isinstance(w, bool) or w < 1 for w in widths):
                raise ValueError(f"parameter '{NODE}.{name}' = {widths!r}: expected a non-empty list of ints >= 1")
            setattr(self, name, [int(w) for w in widths])
        if self.algo not in ALGOS:
            raise ValueError(f"parameter '{NODE}.algo' = {self.algo!r}: allowed one of {ALGOS}")
        for name in ("hl_critic_obs", "ll_critic_obs"):  # the normalised spelling is what is saved
            setattr(self, name, ",".join(parse_obs_selection(getattr(self, name), f"{NODE}.{name}")))

    @property
    def hierarchical(self) -> bool:
        return self.algo in HIERARCHICAL

    @property
    def warmup_checkpoint_step(self) -> int | None:
        """The env step whose state ``warmup_checkpoint`` keeps (the end of skill_critic's warm-up), or None."""
        return self.hl_warmup_steps if self.warmup_checkpoint and self.algo == "skill_critic" else None

    @property
    def has_warmup(self) -> bool:
        """Algorithms whose LL is trained only after the HL warm-up (Alg. 1 line 14)."""
        return self.algo in ("skill_critic", "reskill")

    def path(self, name: str) -> str:
        """A path parameter with {task}, {algo}, {seed} substituted (task: its file stem if a path)."""
        task = self.task.rsplit("/", 1)[-1].removesuffix(".txt")
        return str(getattr(self, name)).format(task=task, algo=self.algo, seed=self.seed)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_params(cls, values: Mapping[str, Any]) -> "AlgoConfig":
        """From resolved trainer parameters (every schema entry present)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown trainer parameters {unknown}")
        return cls(**dict(values))

    @staticmethod
    def saved_config(saved: Mapping[str, Any]) -> dict:
        """A checkpoint's config with the parameters it predates (ADDED_PARAMS) filled in."""
        return {**ADDED_PARAMS, **dict(saved)}

    @classmethod
    def from_saved(cls, saved: Mapping[str, Any]) -> "AlgoConfig":
        """The AlgoConfig of a checkpoint's config, also of one written before ADDED_PARAMS existed."""
        return cls.from_params(cls.saved_config(saved))

    @classmethod
    def resolve(cls, files: Sequence[str] = (), overrides: Mapping[str, Any] | None = None) -> "AlgoConfig":
        """params/trainer.yaml -> each file (e.g. a task overlay) -> overrides, validated."""
        return cls.from_params(resolve(NODE, TRAINER_SCHEMA, files, dict(overrides or {})))


def parse_obs_selection(value: str, param: str) -> list[str]:
    """The words of an observation selection: ['all'], ['agent_centric'] or a list of labels (spaces
    around commas ignored). The labels are checked against the env in ``obs_selection_idx``."""
    words = [w.strip() for w in str(value).split(",")]
    if not all(words):
        raise ValueError(f"parameter '{param}' = {value!r}: expected 'all', 'agent_centric' or "
                         f"comma-separated observation labels (no empty entries)")
    if len(set(words)) != len(words):
        raise ValueError(f"parameter '{param}' = {value!r}: a label appears twice")
    if len(words) > 1 and ({"all", "agent_centric"} & set(words)):
        raise ValueError(f"parameter '{param}' = {value!r}: 'all' and 'agent_centric' stand alone")
    return words


def obs_selection_idx(value: str, spec, param: str) -> list[int]:
    """Observation indices (in the observation's order) selected by ``value`` (``parse_obs_selection``)."""
    words = parse_obs_selection(value, param)
    if words == ["all"]:
        return list(range(len(spec.obs_labels)))
    if words == ["agent_centric"]:
        if not spec.agent_centric:
            raise ValueError(f"parameter '{param}' = 'agent_centric': env '{spec.name}' declares no agent-centric features")
        words = list(spec.agent_centric)
    unknown = [w for w in words if w not in spec.obs_labels]
    if unknown:
        raise ValueError(f"parameter '{param}' = {value!r}: unknown labels {unknown}; env '{spec.name}' has "
                         f"{', '.join(spec.obs_labels)}")
    return sorted(spec.obs_labels.index(w) for w in words)


# ----------------------------------------------------------------------------------------------------
# Agent: policies only
# ----------------------------------------------------------------------------------------------------
class Agent:
    """The policies of one algorithm, with seeded sampling; numpy in, numpy (float32) out.

    Build with ``Agent.build``. ``select_skill`` runs the HL policy (at k = 0), ``act`` the LL policy.
    ``ll_finetune`` (part of ``ll_state_dict``) says whether the LL acts with its trained policy
    (skill_critic: sampled; reskill: residual on) or, during the HL warm-up, with the decoder mean.
    """

    def __init__(
        self,
        algo: str,
        obs_dim: int,
        H: int,
        nz: int,
        act_dim: int,
        *,
        hl: SkillPolicy | None = None,
        ll: LLPolicy | None = None,
        decoder=None,
        residual: ResidualPolicy | None = None,
        flat: FlatActor | None = None,
        warmup_decoder=None,
        residual_weight: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.algo, self.obs_dim, self.H, self.nz, self.act_dim = algo, int(obs_dim), int(H), int(nz), int(act_dim)
        self.hl, self.ll, self.decoder, self.residual, self.flat = hl, ll, decoder, residual, flat
        # skill_critic's LL during the HL warm-up: the frozen Stage 1 decoder itself, so the warm-up acts
        # exactly as SPiRL does (the widened LL policy equals the decoder only up to float rounding: its
        # extra zero input columns change the order of the sums). Constant, rebuilt from Stage 1 by
        # Agent.build, so it is not part of the state dicts.
        self.warmup_decoder = warmup_decoder
        if (algo == "skill_critic") != (warmup_decoder is not None):
            raise ValueError(f"Agent for {algo!r}: warmup_decoder is for skill_critic only, and it needs one")
        self.residual_weight = float(residual_weight)
        self.ll_finetune = algo not in ("skill_critic", "reskill")  # warm-up first for these two
        self._one_hot = torch.eye(self.H).split(1)  # one_hot(k) as (1, H) rows, made once (batch-1 acting)
        self.hl_gen = torch.Generator().manual_seed(int(seed) * 2 + 11)
        self.ll_gen = torch.Generator().manual_seed(int(seed) * 2 + 12)
        expected = {
            "skill_critic": ("hl", "ll"),
            "spirl": ("hl", "decoder"),
            "reskill": ("hl", "decoder", "residual"),
            "sac": ("flat",),
            "bc_sac": ("flat",),
        }[algo]
        have = tuple(n for n in ("hl", "ll", "decoder", "residual", "flat") if getattr(self, n) is not None)
        if have != expected:
            raise ValueError(f"Agent for {algo!r} needs networks {expected}, got {have}")
        self._ll_modules = {n: getattr(self, n) for n in ("ll", "decoder", "residual", "flat") if getattr(self, n) is not None}
        for net in (hl, warmup_decoder, *self._ll_modules.values()):
            if net is not None:
                use_inplace_activations(net)  # these are this Agent's own copies

    @classmethod
    def build(cls, cfg: AlgoConfig, spec, skill_model=None, seed: int | None = None) -> "Agent":
        """Initial policies of ``cfg.algo`` for env ``spec``: from the Stage 1 ``skill_model`` if hierarchical.

        HL policy = the skill prior widened to every observation (``hl_policy_obs`` = all) or the prior's
        own inputs (prior); skill_critic LL policy = the decoder widened likewise (``ll_policy_obs`` = all)
        or on its own inputs (decoder), with std exp(log_sigma_a); spirl/reskill use a frozen copy of the
        decoder.
        """
        check_action_box(spec)
        seed = cfg.seed if seed is None else seed
        with torch.random.fork_rng(devices=[]):  # seeded initial weights, global RNG left untouched
            torch.manual_seed(seed)
            return cls._build(cfg, spec, skill_model, seed)

    @classmethod
    def _build(cls, cfg: AlgoConfig, spec, skill_model, seed: int) -> "Agent":
        all_obs = range(spec.obs_dim)
        if not cfg.hierarchical:
            flat = FlatActor(spec.obs_low, spec.obs_high, spec.act_dim, cfg.actor_hidden)
            return cls(cfg.algo, spec.obs_dim, 1, 0, spec.act_dim, flat=flat, seed=seed)
        if skill_model is None:
            raise ValueError(f"algo {cfg.algo!r} needs a Stage 1 skill model (parameter '{NODE}.skill_checkpoint')")
        sk = skill_model.cfg
        if sk.act_dim != spec.act_dim or sk.obs_dim != spec.obs_dim:
            raise CheckpointMismatchError(
                f"skill model (obs {sk.obs_dim}, act {sk.act_dim}) does not fit env '{spec.name}' "
                f"(obs {spec.obs_dim}, act {spec.act_dim})"
            )
        hl_obs = all_obs if cfg.hl_policy_obs == "all" else skill_model.prior.feature_idx.tolist()
        hl = SkillPolicy.from_prior(skill_model.prior, sk.nz, sk.z_bound, hl_obs)
        kw: dict[str, Any] = {}
        if cfg.algo == "skill_critic":
            ll_obs = all_obs if cfg.ll_policy_obs == "all" else None  # None: the decoder's own inputs
            kw["ll"] = LLPolicy.from_decoder(skill_model.decoder, sk.H, cfg.log_sigma_a, ll_obs)
            kw["warmup_decoder"] = copy.deepcopy(skill_model.decoder).requires_grad_(False)
        else:
            kw["decoder"] = copy.deepcopy(skill_model.decoder).requires_grad_(False)
        if cfg.algo == "reskill":
            kw["residual"] = ResidualPolicy(spec.obs_low, spec.obs_high, sk.nz, sk.H, spec.act_dim, cfg.actor_hidden)
            kw["residual_weight"] = cfg.reskill_residual_weight
        return cls(cfg.algo, spec.obs_dim, sk.H, sk.nz, spec.act_dim, hl=hl, seed=seed, **kw)

    @property
    def hierarchical(self) -> bool:
        return self.hl is not None

    def _obs_tensor(self, obs: np.ndarray) -> torch.Tensor:
        return _row_tensor(obs, self.obs_dim, "observation")

    # ------------------------------------------------------------------ acting
    @torch.inference_mode()
    def select_skill(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """z ~ pi_z(.|s) (z = squash(mean) if deterministic), float32 (nz,); empty for flat algorithms."""
        if self.hl is None:
            return np.zeros(0, np.float32)
        z, _, _ = self.hl.sample(self._obs_tensor(obs), self.hl_gen, deterministic)
        return z[0].numpy().astype(np.float32, copy=False)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, z: np.ndarray, k: int, deterministic: bool = False) -> np.ndarray:
        """LL action in [-1, 1]^A, float32 (A,). ``k`` = steps since the skill was selected (0..H-1)."""
        o = self._obs_tensor(obs)
        if self.flat is not None:
            a, _ = self.flat.sample(o, self.ll_gen, deterministic)
            return a[0].numpy()
        if not 0 <= int(k) < self.H:
            raise ValueError(f"time index k = {k} outside [0, {self.H})")
        zt = _row_tensor(z, self.nz, "skill z")
        oh = self._one_hot[int(k)]
        if self.ll is not None and self.ll_finetune:  # skill_critic after the warm-up
            mean, log_std = self.ll(o, zt, oh)
            a = torch.tanh(mean if deterministic else sample_gaussian(mean, log_std, self.ll_gen))
        elif self.ll is not None:  # skill_critic during the HL warm-up: the decoder mean, as SPiRL
            a = torch.tanh(self.warmup_decoder(o, zt, oh))
        else:  # spirl, reskill: the decoder mean (+ residual)
            a = torch.tanh(self.decoder(o, zt, oh))
            if self.residual is not None and self.ll_finetune:
                res, _ = self.residual.sample(o, zt, oh, self.ll_gen, deterministic)
                a = reskill_action(a, res, self.residual_weight)
        return a[0].numpy()

    # ------------------------------------------------------------------ weights (nodes) and state (resume)
    def hl_state_dict(self) -> dict[str, torch.Tensor]:
        """Weights of the HL policy (empty for flat algorithms), flat name -> tensor."""
        return {} if self.hl is None else {f"hl.{k}": v.detach().clone() for k, v in self.hl.state_dict().items()}

    def ll_state_dict(self) -> dict[str, torch.Tensor]:
        """Weights of the LL networks and the ``ll_finetune`` flag, flat name -> tensor."""
        out = {"ll_finetune": torch.tensor(self.ll_finetune)}
        for name, mod in self._ll_modules.items():
            out.update({f"{name}.{k}": v.detach().clone() for k, v in mod.state_dict().items()})
        return out

    def load_hl_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        if self.hl is None:
            if state:
                raise CheckpointMismatchError(f"{self.algo} has no HL policy, got HL weights {sorted(state)[:3]}...")
            return
        _load_prefixed(self.hl, "hl", state)

    def load_ll_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        if "ll_finetune" not in state:
            raise CheckpointMismatchError("LL state has no 'll_finetune' entry")
        for name, mod in self._ll_modules.items():
            _load_prefixed(mod, name, {k: v for k, v in state.items() if k.startswith(name + ".")})
        known = {"ll_finetune"} | {k for k in state if k.split(".", 1)[0] in self._ll_modules}
        if set(state) - known:
            raise CheckpointMismatchError(f"unexpected LL weights for {self.algo}: {sorted(set(state) - known)[:5]}")
        self.ll_finetune = bool(state["ll_finetune"])

    def state_dict(self) -> dict:
        return {
            "hl": self.hl_state_dict(),
            "ll": self.ll_state_dict(),
            "hl_gen": self.hl_gen.get_state(),
            "ll_gen": self.ll_gen.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.load_hl_state_dict(state["hl"])
        self.load_ll_state_dict(state["ll"])
        self.hl_gen.set_state(state["hl_gen"])
        self.ll_gen.set_state(state["ll_gen"])




def _row_tensor(values, n: int, what: str) -> torch.Tensor:
    """A (1, n) float32 tensor of its own memory (the caller may reuse or freeze its array); ValueError
    unless ``values`` are n finite numbers. np.array copies, torch.from_numpy wraps the copy (cheaper
    than torch.tensor's copy at batch 1)."""
    arr = np.array(values, np.float32)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"{what} must be {n} finite numbers, got shape {arr.shape}")
    return torch.from_numpy(arr).reshape(1, n)


def _load_prefixed(module: torch.nn.Module, prefix: str, state: Mapping[str, torch.Tensor]) -> None:
    sub = {k[len(prefix) + 1:]: v for k, v in state.items() if k.startswith(prefix + ".")}
    try:
        module.load_state_dict(sub)
    except RuntimeError as e:
        raise CheckpointMismatchError(f"'{prefix}' weights do not fit this network: {e}") from e


def check_action_box(spec) -> None:
    """Stage 2 policies emit tanh-squashed actions: the env's action box must be [-1, 1]^A."""
    if not (np.all(spec.act_low == -1.0) and np.all(spec.act_high == 1.0)):
        raise ValueError(
            f"env '{spec.name}': actions must lie in [-1, 1] (tanh policies and decoder), "
            f"got low {spec.act_low.tolist()} high {spec.act_high.tolist()}"
        )


# ----------------------------------------------------------------------------------------------------
# Learner: critics, optimisers, replay, schedule
# ----------------------------------------------------------------------------------------------------
def ll_fields(obs_dim: int, nz: int, act_dim: int) -> dict[str, Field]:
    """Replay columns of low-MDP transitions (float32 except the integer time index)."""
    return {
        "obs": Field((obs_dim,)),
        "z": Field((nz,)),
        "k": Field((), np.int64),
        "action": Field((act_dim,)),
        "reward": Field(()),
        "next_obs": Field((obs_dim,)),
        "terminated": Field(()),
    }


def hl_fields(obs_dim: int, nz: int) -> dict[str, Field]:
    """Replay columns of high-MDP transitions."""
    return {
        "obs": Field((obs_dim,)),
        "z": Field((nz,)),
        "reward": Field(()),
        "next_obs": Field((obs_dim,)),
        "terminated": Field(()),
        "length": Field((), np.int64),
    }


def target_bounds(cfg: AlgoConfig, H: int) -> tuple[float | None, float | None]:
    """(Q^z bound, bound of the LL / flat critic) for ``max_step_reward`` > 0, else (None, None).

    Q^z: H r / (1 - gamma_z) (skills of H steps). Q^a: its targets inside a skill stay below r / (1 - gamma)
    and upon arrival below r + gamma * (Q^z bound) -- the larger of the two; ReSkill's residual critic uses
    the in-skill target only and flat SAC has no skills, so r / (1 - gamma) holds for them.
    """
    r = cfg.max_step_reward
    if r <= 0:
        return None, None
    bound_z = return_bound(r, cfg.gamma_z, H)
    bound_step = return_bound(r, cfg.gamma)
    if cfg.algo == "skill_critic":
        return bound_z, max(bound_step, r + cfg.gamma * bound_z)
    return bound_z, bound_step


class Learner:
    """Everything that learns: an ``Agent`` plus critics, temperatures, optimisers and replay buffers.

    Args:
        cfg: the algorithm configuration.
        spec: EnvSpec of the task (observation bounds for normalisation, action box).
        skill_model: the Stage 1 SkillModel (hierarchical algorithms), or None.

    Use: ``add`` the transitions of a ``TransitionAssembler`` (``make_assembler``), ask ``updates_due``
    after each env step, run ``update``. ``state_dict`` / ``load_state_dict`` resume exactly.
    """

    def __init__(self, cfg: AlgoConfig, spec, skill_model=None) -> None:
        self.cfg = cfg
        self.spec = spec
        self.agent = Agent.build(cfg, spec, skill_model, cfg.seed)
        self.H, self.nz = self.agent.H, self.agent.nz
        self.gen = torch.Generator().manual_seed(cfg.seed * 2 + 13)  # update-time samples
        with torch.random.fork_rng(devices=[]):  # seeded critic weights, global RNG left untouched
            torch.manual_seed(cfg.seed * 2 + 17)
            self._build_parts(cfg, spec, skill_model)
        self.env_steps = 0
        self.bc_done = cfg.algo != "bc_sac"

    def _build_parts(self, cfg: AlgoConfig, spec, skill_model) -> None:
        sac_kw = dict(tau=cfg.tau, lr_actor=cfg.lr_actor, lr_critic=cfg.lr_critic, lr_alpha=cfg.lr_alpha)
        target_entropy = cfg.target_entropy_per_dim * spec.act_dim
        bound_z, bound_a = target_bounds(cfg, self.H)
        lo, hi = spec.obs_low, spec.obs_high
        self.hl: HighLevel | None = None
        self.ll: LowLevel | ResidualLearner | FlatSAC | None = None
        if self.agent.hl is not None:
            self.hl = HighLevel(
                self.agent.hl, skill_model.prior, lo, hi, self.gen, gamma_z=cfg.gamma_z, delta_z=cfg.delta_z,
                critic_hidden=cfg.critic_hidden, alpha_init=cfg.alpha_z_init, target_max=bound_z,
                critic_obs_idx=obs_selection_idx(cfg.hl_critic_obs, spec, f"{NODE}.hl_critic_obs"), **sac_kw,
            )
        if cfg.algo == "skill_critic":
            uniform = cfg.ll_prior == "uniform"
            self.ll = LowLevel(
                self.agent.ll, skill_model.decoder, self.H, self.nz, lo, hi, self.gen, gamma=cfg.gamma,
                delta_a=-target_entropy if uniform else cfg.delta_a, log_sigma_a=cfg.log_sigma_a,
                qa_target_mode=cfg.qa_target, ll_prior=cfg.ll_prior, arrival_regulariser=cfg.arrival_regulariser,
                critic_hidden=cfg.critic_hidden, alpha_init=cfg.alpha_a_init, target_max=bound_a,
                critic_obs_idx=obs_selection_idx(cfg.ll_critic_obs, spec, f"{NODE}.ll_critic_obs"), **sac_kw,
            )
        elif cfg.algo == "reskill":
            self.ll = ResidualLearner(
                self.agent.residual, skill_model.decoder, self.nz, lo, hi, self.gen,
                weight=cfg.reskill_residual_weight, gamma=cfg.gamma, target_entropy=target_entropy,
                critic_hidden=cfg.critic_hidden, alpha_init=cfg.alpha_a_init, target_max=bound_a, **sac_kw,
            )
        elif not cfg.hierarchical:
            self.ll = FlatSAC(
                self.agent.flat, lo, hi, self.gen, gamma=cfg.gamma, target_entropy=target_entropy,
                critic_hidden=cfg.critic_hidden, alpha_init=cfg.alpha_a_init, target_max=bound_a, **sac_kw,
            )
        self.replay_hl = (
            ReplayBuffer(hl_fields(spec.obs_dim, self.nz), cfg.replay_size_hl, seed=cfg.seed * 2 + 14)
            if self.hl is not None else None
        )
        self.replay_ll = (
            ReplayBuffer(ll_fields(spec.obs_dim, self.nz, spec.act_dim), cfg.replay_size_ll, seed=cfg.seed * 2 + 15)
            if self.ll is not None else None
        )

    # ------------------------------------------------------------------ data
    def make_assembler(self, strict: bool = True) -> TransitionAssembler:
        """The TransitionAssembler that produces this learner's transitions."""
        return TransitionAssembler(self.H, hierarchical=self.agent.hierarchical, strict=strict)

    def add(self, transitions: Iterable[LLTransition | HLTransition | None]) -> None:
        """Store transitions (None entries are skipped, so ``add(assembler.add_tick(...))`` works)."""
        for tr in transitions:
            if tr is None:
                continue
            if isinstance(tr, LLTransition):
                if self.replay_ll is not None:  # spirl never trains its LL: nothing to keep
                    self.replay_ll.add(tr._asdict())
            elif isinstance(tr, HLTransition):
                if self.replay_hl is None:
                    raise ValueError(f"algo {self.cfg.algo!r} has no high level: got an HL transition")
                self.replay_hl.add(tr._asdict())
            else:
                raise TypeError(f"expected LLTransition or HLTransition, got {type(tr).__name__}")

    # ------------------------------------------------------------------ schedule
    def in_warmup(self, env_steps: int) -> bool:
        """True during the HL warm-up of skill_critic / reskill (LL frozen at the decoder mean)."""
        return self.cfg.has_warmup and env_steps < self.cfg.hl_warmup_steps

    def in_ll_policy_delay(self, env_steps: int) -> bool:
        """True while skill_critic's LL updates train Q^a alone: the ``ll_policy_delay_steps`` env steps
        after the warm-up (the steps until ``updates_due`` last set ``env_steps``, in the update)."""
        cfg = self.cfg
        return cfg.algo == "skill_critic" and env_steps < cfg.hl_warmup_steps + cfg.ll_policy_delay_steps

    def next_policy_sync(self, env_steps: int) -> int:
        """The first env-step count > ``env_steps`` at which the acting policies load the learner's weights.

        Sync points: every ``policy_sync_interval`` env steps, and the end of the HL warm-up (so the LL
        starts exploring exactly then). Between two sync points the acting weights are fixed -- in the
        runner and, through ``valid_until`` on the weights topics, in the node graph alike.
        """
        cfg = self.cfg
        nxt = (env_steps // cfg.policy_sync_interval + 1) * cfg.policy_sync_interval
        if cfg.has_warmup and env_steps < cfg.hl_warmup_steps < nxt:
            nxt = cfg.hl_warmup_steps
        return nxt

    def updates_due(self, env_steps: int) -> tuple[int, int]:
        """(n_hl, n_ll) gradient updates owed after ``env_steps`` environment steps.

        HL: ``hl_updates_per_skill`` per H env steps after ``learning_starts``; LL: ``ll_updates_per_step``
        per env step after ``learning_starts`` and, for skill_critic/reskill, after the HL warm-up.
        Also advances the schedule: when the warm-up ends the Agent's LL switches to its trained
        (stochastic) policy (``Agent.ll_finetune``, shipped with ``ll_state_dict``).
        """
        cfg = self.cfg
        self.env_steps = int(env_steps)
        self.agent.ll_finetune = not self.in_warmup(env_steps)
        n_hl = n_ll = 0
        if self.hl is not None and len(self.replay_hl) > 0:
            owed = math.floor(cfg.hl_updates_per_skill * max(0, env_steps - cfg.learning_starts) / self.H)
            n_hl = max(0, owed - self.hl.updates)
        if self.ll is not None and len(self.replay_ll) > 0:
            start = max(cfg.learning_starts, cfg.hl_warmup_steps) if cfg.has_warmup else cfg.learning_starts
            owed = math.floor(cfg.ll_updates_per_step * max(0, env_steps - start))
            n_ll = max(0, owed - self.ll.updates)
        return n_hl, n_ll

    def update(self, n_hl: int = 1, n_ll: int = 1) -> dict[str, float]:
        """Run n_hl HL then n_ll LL gradient updates (Alg. 1 lines 10-15); metrics of the last of each."""
        metrics: dict[str, torch.Tensor] = {}
        if n_hl and self.hl is None:
            raise ValueError(f"algo {self.cfg.algo!r} has no high level to update")
        if n_ll and self.ll is None:
            raise ValueError(f"algo {self.cfg.algo!r} has no trainable low level")
        for _ in range(int(n_hl)):
            metrics.update(self.hl.update(self.replay_hl.sample(self.cfg.batch_size_hl)))
        train_policy = not self.in_ll_policy_delay(self.env_steps)
        for _ in range(int(n_ll)):
            batch = self.replay_ll.sample(self.cfg.batch_size_ll)
            if isinstance(self.ll, LowLevel):
                metrics.update(self.ll.update(batch, self.hl, train_policy))
            else:
                metrics.update(self.ll.update(batch))
        out = {k: float(v) for k, v in metrics.items()}
        for name, part in (("hl", self.hl), ("ll", self.ll)):
            if part is not None:
                out[f"{name}/updates"] = float(part.updates)
        return out

    def pretrain(self, demos=None, progress=None) -> dict[str, float]:
        """bc_sac: behaviour cloning on ``demos`` (a DemoDataset) once; a no-op for the other algorithms."""
        if self.bc_done:
            return {}
        if demos is None:
            raise ValueError(f"bc_sac needs demonstrations (parameter '{NODE}.dataset')")
        labels = getattr(demos, "obs_labels", None)
        if labels is not None and tuple(labels) != tuple(self.spec.obs_labels):
            raise CheckpointMismatchError(
                f"demonstrations have observations {list(labels)}, env '{self.spec.name}' has {list(self.spec.obs_labels)}"
            )
        rng = np.random.default_rng(self.cfg.seed * 2 + 16)
        loss = self.ll.behaviour_clone(
            demos.observations, demos.actions, self.cfg.bc_steps, self.cfg.batch_size_ll, rng, progress
        )
        self.bc_done = True
        return {"bc/loss": loss}

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self, include_replay: bool = True) -> dict:
        """Everything needed to resume exactly: networks, optimisers, temperatures, counters, RNGs, replay."""
        return {
            "format": LEARNER_FORMAT,
            "algo": self.cfg.algo,
            "config": self.cfg.to_dict(),
            "spec": self.spec.to_dict(),
            "agent": self.agent.state_dict(),
            "hl": None if self.hl is None else self.hl.state_dict(),
            "ll": None if self.ll is None else self.ll.state_dict(),
            "gen": self.gen.get_state(),
            "replay_hl": None if self.replay_hl is None else self.replay_hl.state_dict(include_replay),
            "replay_ll": None if self.replay_ll is None else self.replay_ll.state_dict(include_replay),
            "env_steps": self.env_steps,
            "bc_done": self.bc_done,
        }

    def load_state_dict(self, state: dict) -> None:
        if state.get("format") != LEARNER_FORMAT:
            raise CheckpointMismatchError(f"not a learner state (format {state.get('format')!r})")
        if state["algo"] != self.cfg.algo:
            raise CheckpointMismatchError(f"checkpoint is for algo {state['algo']!r}, this learner is {self.cfg.algo!r}")
        if state["spec"]["obs_labels"] != list(self.spec.obs_labels):
            raise CheckpointMismatchError("checkpoint was made for other observations (obs labels differ)")
        try:
            self.agent.load_state_dict(state["agent"])
            for part, key in ((self.hl, "hl"), (self.ll, "ll")):
                if part is not None:
                    part.load_state_dict(state[key])
            for buf, key in ((self.replay_hl, "replay_hl"), (self.replay_ll, "replay_ll")):
                if buf is not None:
                    buf.load_state_dict(state[key])
        except (RuntimeError, KeyError, ValueError) as e:
            raise CheckpointMismatchError(f"learner checkpoint does not fit this configuration: {e}") from e
        self.gen.set_state(state["gen"])
        self.env_steps = int(state["env_steps"])
        self.bc_done = bool(state["bc_done"])
