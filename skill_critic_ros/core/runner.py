"""In-process Stage 2 runner: collect, update, evaluate, log, checkpoint, resume (ROS-free).

``run_training(cfg)`` trains any algorithm end to end from a Stage 1 checkpoint in one command (the
HL warm-up and the joint fine-tuning are one schedule, NOTES defect 5). The environment loop calls
exactly the functions the ROS nodes call -- ``Agent.select_skill`` / ``Agent.act`` (skill_selector,
ll_policy), ``TransitionAssembler.add_tick`` + ``Learner.add`` / ``updates_due`` / ``update`` /
``next_policy_sync`` (trainer)
-- so the in-process and the distributed system learn the same way.

Acting weights: the environment is driven by a separate acting Agent that takes the learner's weights
only at the sync points of ``Learner.next_policy_sync`` (every ``policy_sync_interval`` env steps and at
the end of the HL warm-up), exactly like the policy nodes of the ROS graph; evaluation uses the
learner's newest weights.

Exact resume: the checkpoint holds the learner (networks, optimisers, temperatures, counters, RNG
states, replay), the acting Agent (its weights and sampling RNGs), the assembler's skill in progress and
the episode in progress (its reset seed and the
actions taken so far). On resume the episode is re-simulated from its seed and actions -- environments
are deterministic given both -- and the re-simulated observation must equal the saved one bit for bit.
Training N steps in one go or N/2 + resume + N/2 therefore gives identical parameters
(tests/test_stage2_runner.py). Evaluation uses its own environment instance and deterministic
policies, so it consumes no training randomness.

Forks (``fork_run``): with ``warmup_checkpoint`` a skill_critic run also keeps the checkpoint of the
step its HL warm-up ends. Another run -- same warm-up, other LL settings (``FORKABLE_CHANGES``) -- can
start there: the LL learner, untouched until then, is rebuilt from the new configuration and everything
else (HL, replay, RNGs, the episode in progress) continues. The paper's ablations are such forks: "all
methods use N_HL-warm-up = 1M, then are trained via Skill-Critic with the specified hyperparameter".
A fork with the source's own configuration continues it bit for bit (tests/test_stage2_runner.py).
A spirl run may fork there too: Skill-Critic's warm-up is SPiRL's bit for bit, so a SPiRL run that
continues it (the HL alone, the LL at the decoder mean) is a SPiRL run from step 0 -- same data, same HL,
same RNG streams -- which pairs the two methods on one warm-up (tested against a SPiRL run from scratch).
A reskill run likewise: its warm-up is Skill-Critic's too (the residual is off until it ends), and after
the fork it trains its residual LL (tested against a ReSkill run from scratch).
"""
from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from sim_bridge.env_api import episode_seed
from skill_critic_ros.core.algo import AlgoConfig, Agent, Learner
from skill_critic_ros.core.io import CheckpointError, CheckpointMismatchError, atomic_torch_save, safe_torch_load
from skill_critic_ros.core.logger import MetricLogger

CHECKPOINT_NAME = "checkpoint.pt"
WARMUP_CHECKPOINT_NAME = "checkpoint_warmup.pt"
RUN_FORMAT = "skill_critic_ros.stage2_run/1"
# Parameters a resumed run may change; any other difference to the checkpoint's config is refused.
RESUMABLE_CHANGES = frozenset({
    "total_steps", "resume", "eval_interval", "eval_episodes", "checkpoint_interval", "checkpoint_replay",
    "log_interval", "progress_interval_s", "tensorboard", "num_threads", "run_dir",
    "join_timeout", "metrics_period",  # trainer node only: no effect on learning
    "warmup_checkpoint",
})
FORK_ALGOS = ("skill_critic", "spirl", "reskill")  # what may start at a skill_critic warm-up checkpoint
# Parameters a fork at the end of the warm-up may change as well: they act on the LL learner only, which
# does nothing during the warm-up and is rebuilt at the fork (fork_run).
FORKABLE_CHANGES = frozenset({
    "delta_a", "log_sigma_a", "alpha_a_init", "qa_target", "ll_prior", "arrival_regulariser",
    "target_entropy_per_dim", "ll_updates_per_step", "batch_size_ll", "ll_policy_delay_steps",
    "ll_policy_obs", "ll_critic_obs", "reskill_residual_weight",
})
# HL settings a diagnostic fork may change when asked to by name (``fork_state(allow=...)``, train_main
# --fork-allow): constants of the HL update that no saved state holds (an optimiser's learning rate, say,
# is in its state and would silently stay the source's). Such a run continues a warm-up made under other
# HL settings, so it is a diagnostic, not one schedule.
DIAGNOSTIC_CHANGES = frozenset({"delta_z", "gamma_z", "max_step_reward"})


def eval_episode_seed(seed: int, episode: int) -> int:
    """Reset seed of evaluation episode ``episode``: the same episodes at every evaluation."""
    return 2**40 + seed * 1_000_003 + episode


def make_task_env(cfg: AlgoConfig):
    """The task's environment with the trainer's overrides (sim_bridge.make_env)."""
    from sim_bridge.registry import make_env

    overrides = {"max_episode_steps": cfg.max_episode_steps} if cfg.max_episode_steps > 0 else {}
    return make_env(cfg.task, **overrides)


# ----------------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------------
@dataclass
class EpisodeStats:
    ret: float = 0.0
    length: int = 0
    success: bool = False
    time_to_goal: float = math.nan  # first step (1-based) at the goal

    def record(self, reward: float, info: dict) -> None:
        self.ret += float(reward)
        self.length += 1
        at_goal = bool(info.get("success", reward > 0))
        if at_goal and not self.success:
            self.success, self.time_to_goal = True, float(self.length)


def rollout(agent: Agent, env, seed: int, deterministic: bool = True,
            ll_deterministic: bool | None = None) -> EpisodeStats:
    """One full episode with ``agent`` (HL every H steps, LL every step); the HL acts with its mean if
    ``deterministic``, the LL if ``ll_deterministic`` (default: the same as the HL)."""
    ll_deterministic = deterministic if ll_deterministic is None else ll_deterministic
    obs, _ = env.reset(seed=seed)
    stats, k, z = EpisodeStats(), 0, np.zeros(0, np.float32)
    while True:
        if agent.hierarchical and k == 0:
            z = agent.select_skill(obs, deterministic)
        a = agent.act(obs, z, k, ll_deterministic)
        obs, r, terminated, truncated, info = env.step(a)
        stats.record(r, info)
        k = (k + 1) % agent.H
        if terminated or truncated:
            return stats


def evaluation_rollouts(agent: Agent, env, episodes: int, seed: int, hl_sample: bool = False,
                        ll_sample: bool = False) -> list[EpisodeStats]:
    """The policies on the evaluation's fixed episodes 0 .. episodes-1 (the same at every evaluation):
    deterministic (the evaluation), or with the HL's and/or the LL's samples as in training (a diagnostic).

    A sampled episode i draws from the agent's generators seeded with that episode's reset seed, so it is
    the same whatever ran before; the generators' states are put back afterwards, so a sampled
    evaluation of a learner's agent consumes none of its training randomness.
    """
    if not (hl_sample or ll_sample):
        return [rollout(agent, env, eval_episode_seed(seed, i), deterministic=True) for i in range(episodes)]
    saved = agent.hl_gen.get_state(), agent.ll_gen.get_state()
    try:
        runs = []
        for i in range(episodes):
            s = eval_episode_seed(seed, i)
            agent.hl_gen.manual_seed(2 * s + 1)
            agent.ll_gen.manual_seed(2 * s + 2)
            runs.append(rollout(agent, env, s, deterministic=not hl_sample, ll_deterministic=not ll_sample))
        return runs
    finally:
        agent.hl_gen.set_state(saved[0])
        agent.ll_gen.set_state(saved[1])


def evaluate(agent: Agent, env, episodes: int, seed: int) -> dict[str, float]:
    """Deterministic policies on ``episodes`` fixed episodes: mean return, success rate, time to goal."""
    runs = evaluation_rollouts(agent, env, episodes, seed)
    reached = [r.time_to_goal for r in runs if r.success]
    return {
        "eval/return": float(np.mean([r.ret for r in runs])),
        "eval/success": float(np.mean([r.success for r in runs])),
        "eval/time_to_goal": float(np.mean(reached)) if reached else math.nan,
        "eval/length": float(np.mean([r.length for r in runs])),
    }


# ----------------------------------------------------------------------------------------------------
# Collection state (what a checkpoint must hold besides the learner)
# ----------------------------------------------------------------------------------------------------
@dataclass
class Collector:
    """The episode in progress: current obs, skill, time index and the actions taken so far."""

    episode: int = 0
    obs: np.ndarray | None = None
    z: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    k: int = 0
    actions: list = field(default_factory=list)
    stats: EpisodeStats = field(default_factory=EpisodeStats)

    def start(self, env, seed: int) -> None:
        self.obs, _ = env.reset(seed=episode_seed(seed, self.episode))
        self.k, self.actions, self.stats = 0, [], EpisodeStats()

    def state_dict(self) -> dict:
        s = self.stats
        return {
            "episode": self.episode,
            "obs": torch.from_numpy(self.obs.copy()),
            "z": torch.from_numpy(self.z.copy()),
            "k": self.k,
            "actions": torch.from_numpy(np.stack(self.actions).astype(np.float32) if self.actions
                                        else np.zeros((0, 0), np.float32)),
            "stats": [s.ret, s.length, s.success, s.time_to_goal],
        }

    def restore(self, state: dict, env, seed: int) -> None:
        """Re-simulate the saved episode from its seed and actions; the obs must match exactly."""
        self.episode = int(state["episode"])
        self.start(env, seed)
        for a in state["actions"].numpy():
            obs, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                raise CheckpointError("re-simulated episode ended early: the environment is not deterministic")
            self.obs = obs
            self.actions.append(a)
        if not np.array_equal(self.obs, state["obs"].numpy()):
            raise CheckpointError(
                "re-simulating the episode in progress gave another observation than the checkpoint's: "
                "the environment (or its version) differs from the one that was trained"
            )
        self.z, self.k = state["z"].numpy().copy(), int(state["k"])
        ret, length, success, ttg = state["stats"]
        self.stats = EpisodeStats(float(ret), int(length), bool(success), float(ttg))


# ----------------------------------------------------------------------------------------------------
# Progress reporting
# ----------------------------------------------------------------------------------------------------
class RateMeter:
    """Events per second between successive ``rates`` calls (env steps and gradient updates)."""

    def __init__(self, step: int, updates: int) -> None:
        self.t_last, self.step_last, self.updates_last = time.perf_counter(), step, updates

    def rates(self, step: int, updates: int) -> tuple[float, float]:
        """(env steps/s, updates/s) since the previous call."""
        now = time.perf_counter()
        dt = max(now - self.t_last, 1e-9)
        out = ((step - self.step_last) / dt, (updates - self.updates_last) / dt)
        self.t_last, self.step_last, self.updates_last = now, step, updates
        return out


class Progress:
    """A periodic one-line report: steps, env steps/s, updates/s, ETA, latest return and eval success."""

    def __init__(self, cfg: AlgoConfig, start_step: int, updates: int, write: Callable[[str], None]) -> None:
        self.cfg, self.write = cfg, write
        self.meter = RateMeter(start_step, updates)
        self.last_return = math.nan
        self.last_eval = math.nan

    def maybe_report(self, step: int, updates: int, force: bool = False) -> None:
        if self.cfg.progress_interval_s <= 0:
            return
        now = time.perf_counter()
        if not force and now - self.meter.t_last < self.cfg.progress_interval_s:
            return
        sps, ups = self.meter.rates(step, updates)
        eta = (self.cfg.total_steps - step) / sps if sps > 0 else math.inf  # at the current rate
        self.write(
            f"[{self.cfg.algo} {self.cfg.task}] step {step}/{self.cfg.total_steps} "
            f"({100.0 * step / self.cfg.total_steps:.1f}%) | {sps:.0f} env steps/s | {ups:.1f} updates/s | "
            f"ETA {_fmt_time(eta)} | last return {self.last_return:.1f} | eval success {self.last_eval:.2f}"
        )


def _fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------------
# The runner
# ----------------------------------------------------------------------------------------------------
def sync_policies(acting: Agent, learned: Agent) -> None:
    """Copy the learner's policy weights (and its warm-up flag) into the acting Agent."""
    acting.load_hl_state_dict(learned.hl_state_dict())
    acting.load_ll_state_dict(learned.ll_state_dict())


def load_skill_model(cfg: AlgoConfig, spec):
    """The Stage 1 model at ``cfg.skill_checkpoint`` (checked against ``spec``), or None for flat algos."""
    if not cfg.hierarchical:
        return None
    from skill_critic_ros.core.skills import load_skill_checkpoint

    return load_skill_checkpoint(cfg.path("skill_checkpoint"), spec)[0]


def load_demos(cfg: AlgoConfig):
    """The demonstrations at ``cfg.dataset`` for bc_sac, else None."""
    if cfg.algo != "bc_sac":
        return None
    from sim_bridge.dataset import load_dataset

    return load_dataset(cfg.path("dataset"))


# Input files a run may find at another path than its checkpoint names (a copied or moved runs root), as
# long as both files exist and hold the same content: the Stage 1 model (its weights' digest) and the
# demonstrations (their fingerprint).
MOVABLE_INPUTS = ("skill_checkpoint", "dataset")


def same_input_content(name: str, a: str, b: str) -> bool:
    """Whether the files ``a`` and ``b`` of the input parameter ``name`` (MOVABLE_INPUTS) hold the same
    content; False if either cannot be read."""
    try:
        if name == "skill_checkpoint":
            from skill_critic_ros.core.skills import skill_weights_sha256

            return skill_weights_sha256(a) == skill_weights_sha256(b)
        from sim_bridge.dataset import load_dataset

        return load_dataset(a).fingerprint() == load_dataset(b).fingerprint()
    except (OSError, ValueError, KeyError, CheckpointError):
        return False


def config_changes(saved: dict, cfg: AlgoConfig, allowed: frozenset) -> str:
    """The parameters outside ``allowed`` in which ``cfg`` differs from a checkpoint's config, as text
    ("name: checkpoint A vs now B, ..."; "" if none); a config older than ADDED_PARAMS is filled in first.
    A MOVABLE_INPUTS path that differs counts only if the two files' contents differ (or one is missing)."""
    now, saved = cfg.to_dict(), AlgoConfig.saved_config(saved)
    changes = []
    for k in sorted(now):
        if k in allowed or saved.get(k) == now[k]:
            continue
        if k in MOVABLE_INPUTS and saved.get(k) and now[k]:
            old_path = dataclasses.replace(cfg, **{k: saved[k]}).path(k)  # its {task} etc. as now's
            if same_input_content(k, old_path, cfg.path(k)):
                continue
            changes.append(f"{k}: checkpoint {saved.get(k)!r} vs now {now[k]!r} (other content, or a file is missing)")
            continue
        changes.append(f"{k}: checkpoint {saved.get(k)!r} vs now {now[k]!r}")
    return ", ".join(changes)


def check_resumable(saved: dict, cfg: AlgoConfig) -> None:
    """Refuse to resume a checkpoint whose algorithmic configuration differs from ``cfg``."""
    text = config_changes(saved, cfg, RESUMABLE_CHANGES)
    if text:
        raise CheckpointMismatchError(f"cannot resume with a different configuration ({text})")


def fork_state(source: dict, cfg: AlgoConfig, spec, skill_model, allow: frozenset = frozenset()) -> dict:
    """A checkpoint that continues ``source`` under ``cfg``: the LL learner and LL policies rebuilt from
    ``cfg``, all else kept. ``source``: a skill_critic checkpoint of the runner or the trainer node taken
    at the end of its HL warm-up (``warmup_checkpoint``); the result keeps its format.

    Refused (CheckpointMismatchError) unless the source is skill_critic and this run skill_critic,
    spirl (``_spirl_continuation``) or reskill (``_reskill_continuation``), the source stands exactly at
    the end of its warm-up with no LL update made, and the configurations differ only in
    RESUMABLE_CHANGES, FORKABLE_CHANGES and ``allow`` (a subset of DIAGNOSTIC_CHANGES).

    A skill_critic ``cfg`` with a longer ``hl_warmup_steps`` than the source's extends the warm-up
    (``is_warmup_extension``): the LL stays frozen at the decoder mean until the new end, so the run is
    the one that had the longer warm-up from step 0, bit for bit (its metrics rows at the source's
    warm-up end are rewritten by ``fork_run``). Its source's warm-up must end on a policy sync point.
    """
    if not set(allow) <= DIAGNOSTIC_CHANGES:
        raise CheckpointMismatchError(
            f"a fork may be allowed to change only {sorted(DIAGNOSTIC_CHANGES)} as well, not {sorted(set(allow) - DIAGNOSTIC_CHANGES)}")
    allow = frozenset(allow)
    if not {"config", "env_steps", "learner"} <= set(source):
        raise CheckpointError(f"not a Stage 2 checkpoint (format {source.get('format')!r})")
    saved = AlgoConfig.saved_config(source["config"])
    if cfg.algo not in FORK_ALGOS or saved.get("algo") != "skill_critic":
        raise CheckpointMismatchError(
            f"only {', '.join(FORK_ALGOS)} runs fork, from a skill_critic warm-up "
            f"(source {saved.get('algo')!r}, this run {cfg.algo!r})")
    steps = int(source["env_steps"])
    if steps != int(saved["hl_warmup_steps"]) or source["learner"]["ll"]["updates"] != 0:
        raise CheckpointMismatchError(
            f"a fork starts at the end of the HL warm-up: this checkpoint is at env step {steps} with "
            f"{source['learner']['ll']['updates']} LL updates, its warm-up ends at {saved['hl_warmup_steps']}")
    extends = is_warmup_extension(source, cfg)
    changeable = (FORKABLE_CHANGES | allow | ({"algo"} if cfg.algo != "skill_critic" else frozenset())
                  | ({"hl_warmup_steps"} if extends else frozenset()))
    text = config_changes(saved, cfg, RESUMABLE_CHANGES | changeable)
    if text:
        hint = ("; hl_warmup_steps only to a longer warm-up of skill_critic"
                if "hl_warmup_steps" in text and cfg.algo == "skill_critic" else "")
        raise CheckpointMismatchError(f"a fork may change only {sorted(changeable)} ({text}){hint}")
    if (cfg.algo == "spirl" or extends) and int(saved["hl_warmup_steps"]) % cfg.policy_sync_interval:
        # skill_critic syncs the acting policies at the end of its warm-up as well, spirl (and a run whose
        # warm-up goes on) only every policy_sync_interval steps
        what = "an extended warm-up" if extends else "a spirl fork"
        raise CheckpointMismatchError(
            f"{what} needs the source's warm-up ({saved['hl_warmup_steps']} steps) to end on a policy "
            f"sync point (policy_sync_interval {cfg.policy_sync_interval}), or its acting HL would differ")
    now = cfg.to_dict()
    # seeded like the source, so with unchanged settings its LL is the source's, bit for bit
    fresh = Learner(cfg, spec, skill_model).state_dict(include_replay=False)
    if cfg.algo == "spirl":
        return _spirl_continuation(source, now, fresh)
    if cfg.algo == "reskill":
        return _reskill_continuation(source, now, fresh)
    return _skill_critic_continuation(source, now, fresh, extends)


def is_warmup_extension(source: dict, cfg: AlgoConfig) -> bool:
    """True if ``cfg`` continues the warm-up checkpoint ``source`` as a skill_critic run whose HL warm-up
    is longer than the source's (the source ended its warm-up at its env step; this run's goes on)."""
    return cfg.algo == "skill_critic" and cfg.hl_warmup_steps > int(source["env_steps"])


def _continuation(source: dict, now: dict, learner: dict, agent: Callable[[dict], dict]) -> dict:
    """The forked checkpoint: ``source`` and the learner state ``learner``, both under config ``now``;
    the learner's agent is ``agent`` of the source learner's, and so is the acting agent where the
    source has one."""
    learner = dict(learner, config=now, agent=agent(source["learner"]["agent"]))
    state = dict(source, config=now, learner=learner)
    if "acting_agent" in source:  # the runner's; the trainer node's checkpoints hold the learner's only
        state["acting_agent"] = agent(source["acting_agent"])
    return state


def _skill_critic_continuation(source: dict, now: dict, fresh: dict, extends: bool) -> dict:
    """fork_state for a skill_critic run (config ``now``, a new learner's state ``fresh``): all of the
    source but its LL learner and LL policy, which are ``fresh``'s. The warm-up flag is the source's, or
    still warming up where this run's warm-up is longer (``extends``)."""
    def agent(src_agent: dict) -> dict:
        finetune = torch.tensor(False) if extends else src_agent["ll"]["ll_finetune"]
        return dict(src_agent, ll={**fresh["agent"]["ll"], "ll_finetune": finetune})

    return _continuation(source, now, dict(source["learner"], ll=fresh["ll"]), agent)


def _spirl_continuation(source: dict, now: dict, fresh: dict) -> dict:
    """fork_state for a spirl run (config ``now``, a new spirl learner's state ``fresh``): the source's
    HL (policy, critic, temperature, optimisers), HL replay, update and sampling generators and episode
    in progress, with SPiRL's LL (the frozen decoder) and no LL learner or LL replay."""
    src = source["learner"]
    learner = dict(fresh, hl=src["hl"], gen=src["gen"], replay_hl=src["replay_hl"],
                   env_steps=src["env_steps"], bc_done=src["bc_done"])

    def agent(src_agent: dict) -> dict:  # the source's HL and generators, SPiRL's decoder as the LL
        return dict(src_agent, ll=fresh["agent"]["ll"])

    return _continuation(source, now, learner, agent)


def _reskill_continuation(source: dict, now: dict, fresh: dict) -> dict:
    """fork_state for a reskill run (config ``now``, a new reskill learner's state ``fresh``). ReSkill's
    warm-up is Skill-Critic's: the same HL, the LL at the decoder mean (residual off), and the same LL
    transitions kept (the executed action, in a buffer seeded alike). So the source's HL, generators,
    replays and episode in progress continue, with ReSkill's LL: the frozen decoder and a fresh residual
    policy and residual SAC learner. The warm-up flag is the source's, as in a skill_critic fork."""
    def agent(src_agent: dict) -> dict:
        return dict(src_agent, ll={**fresh["agent"]["ll"], "ll_finetune": src_agent["ll"]["ll_finetune"]})

    return _continuation(source, now, dict(source["learner"], algo=fresh["algo"], ll=fresh["ll"]), agent)


def fork_run(source_path: str | Path, cfg: AlgoConfig, write: Callable[[str], None] = _stderr,
             allow: frozenset = frozenset()) -> Path:
    """Write ``<run_dir>/checkpoint.pt`` for a run that starts at the warm-up checkpoint ``source_path``
    (fork_state, with ``allow``), with the source's metrics.csv rows up to the fork (not its TensorBoard
    events); ``run_training`` with ``resume=true`` then continues it. Returns the checkpoint path."""
    source_path = Path(source_path)
    source = safe_torch_load(source_path)
    env = make_task_env(cfg)
    skill_model = load_skill_model(cfg, env.spec)
    state = fork_state(source, cfg, env.spec, skill_model, allow)
    run_dir = Path(cfg.path("run_dir"))
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt = run_dir / CHECKPOINT_NAME
    src_csv, dst_csv = source_path.parent / "metrics.csv", run_dir / "metrics.csv"
    if src_csv.is_file() and src_csv.resolve() != dst_csv.resolve():
        shutil.copyfile(src_csv, dst_csv)
    logged = MetricLogger(run_dir, tensorboard=False) if dst_csv.is_file() else None
    if logged is not None:
        logged.truncate_after(int(state["env_steps"]))  # the source's rows to the fork, as a resume keeps them
    changed = f" (diagnostic: {', '.join(f'{k}={getattr(cfg, k)}' for k in sorted(allow))})" if allow else ""
    if is_warmup_extension(source, cfg):
        if logged is not None:
            rewrite_warmup_end_rows(logged, state, cfg, skill_model, make_task_env(cfg))
        changed += f" (its warm-up extended to {cfg.hl_warmup_steps} env steps)"
    atomic_torch_save(state, ckpt)  # last: a run dir with a checkpoint holds a finished fork (train_main)
    write(f"[{cfg.algo} {cfg.task}] forked from {source_path} at env step {state['env_steps']}{changed}")
    return ckpt


def rewrite_warmup_end_rows(logged: MetricLogger, state: dict, cfg: AlgoConfig, skill_model, eval_env) -> None:
    """For a warm-up extension (``state`` from fork_state, config ``cfg``): the rows its source logged at
    the end of its warm-up (in ``logged``, the fork's metrics), rewritten as a run whose warm-up goes on
    logs them -- still in the warm-up (``schedule/warmup``) and evaluated on ``eval_env`` with the LL at
    the decoder mean (the source's evaluation there used its new LL policy). The rest stays the source's."""
    step = int(state["env_steps"])
    values = {"schedule/warmup": 1.0}
    if logged.has_value(step, "eval/return"):  # as run_training's run_eval: the learner's agent, deterministic
        agent = Agent.build(cfg, eval_env.spec, skill_model, cfg.seed)
        agent.load_state_dict(state["learner"]["agent"])
        values.update(evaluate(agent, eval_env, cfg.eval_episodes, cfg.seed))
    logged.update_step(step, values)  # each row keeps its own columns: the warm-up flag, the evaluation


def run_training(
    cfg: AlgoConfig,
    env=None,
    eval_env=None,
    skill_model=None,
    demos=None,
    write: Callable[[str], None] = _stderr,
) -> dict[str, Any]:
    """Train ``cfg.algo`` for ``cfg.total_steps`` env steps (continuing a checkpoint if ``cfg.resume``).

    ``env`` / ``eval_env`` default to the task's environment (two instances); ``skill_model`` and
    ``demos`` default to those at ``cfg.skill_checkpoint`` / ``cfg.dataset``. Writes
    ``<run_dir>/metrics.csv`` (+ TensorBoard) and ``<run_dir>/checkpoint.pt``; returns a summary dict.
    """
    torch.set_num_threads(cfg.num_threads)
    env = env if env is not None else make_task_env(cfg)
    eval_env = eval_env if eval_env is not None else make_task_env(cfg)
    spec = env.spec
    skill_model = skill_model if skill_model is not None else load_skill_model(cfg, spec)
    demos = demos if demos is not None else load_demos(cfg)
    run_dir = Path(cfg.path("run_dir"))
    ckpt_path = run_dir / CHECKPOINT_NAME

    learner = Learner(cfg, spec, skill_model)
    # The acting policies: a separate Agent (as in the node graph, where skill_selector and ll_policy hold
    # their own) that loads the learner's weights at the sync points only (Learner.next_policy_sync).
    acting = Agent.build(cfg, spec, skill_model, cfg.seed)
    sync_policies(acting, learner.agent)
    assembler = learner.make_assembler(strict=True)
    collector = Collector()
    env_steps = 0
    resumed = False
    if cfg.resume and ckpt_path.is_file():
        state = safe_torch_load(ckpt_path)
        if state.get("format") != RUN_FORMAT:
            raise CheckpointError(f"{ckpt_path}: not a Stage 2 run checkpoint")
        check_resumable(state["config"], cfg)
        learner.load_state_dict(state["learner"])
        acting.load_state_dict(state["acting_agent"])
        assembler.load_state_dict(state["assembler"])
        collector.restore(state["collector"], env, cfg.seed)
        env_steps = int(state["env_steps"])
        resumed = True
    else:
        collector.start(env, cfg.seed)

    logger = MetricLogger(run_dir, tensorboard=cfg.tensorboard)
    if resumed:
        logger.truncate_after(env_steps)
    write(
        f"[{cfg.algo} {cfg.task}] {'resuming at step ' + str(env_steps) if resumed else 'starting'}; "
        f"run dir {run_dir}; total {cfg.total_steps} env steps"
    )
    if not learner.bc_done:
        write(f"[{cfg.algo}] behaviour cloning for {cfg.bc_steps} steps")
        logger.log(env_steps, learner.pretrain(demos))
        sync_policies(acting, learner.agent)  # act with the cloned actor from the first step (a sync point)

    def total_updates() -> int:
        return sum(p.updates for p in (learner.hl, learner.ll) if p is not None)

    progress = Progress(cfg, env_steps, total_updates(), write)
    log_rates = RateMeter(env_steps, total_updates())  # the rates written to the metrics

    def save_checkpoint(path: Path = ckpt_path) -> None:
        atomic_torch_save(
            {
                "format": RUN_FORMAT,
                "config": cfg.to_dict(),
                "env_steps": env_steps,
                "learner": learner.state_dict(include_replay=cfg.checkpoint_replay),
                "acting_agent": acting.state_dict(),
                "assembler": assembler.state_dict(),
                "collector": collector.state_dict(),
            },
            path,
        )

    def run_eval() -> dict[str, float]:
        if cfg.eval_episodes == 0:
            return {}
        metrics = evaluate(learner.agent, eval_env, cfg.eval_episodes, cfg.seed)  # the newest weights
        progress.last_eval = metrics["eval/success"]
        logger.log(env_steps, metrics)
        return metrics

    last_metrics: dict[str, float] = {}
    last_eval: dict[str, float] = {}
    t_start = time.perf_counter()
    while env_steps < cfg.total_steps:
        c = collector
        if acting.hierarchical and c.k == 0:
            c.z = acting.select_skill(c.obs)
        a = acting.act(c.obs, c.z, c.k)
        next_obs, r, terminated, truncated, info = env.step(a)
        c.actions.append(a)
        c.stats.record(r, info)
        learner.add(assembler.add_tick(c.obs, c.z, c.k, a, r, next_obs, terminated, truncated))
        env_steps += 1
        c.k = (c.k + 1) % acting.H

        n_hl, n_ll = learner.updates_due(env_steps)
        if n_hl or n_ll:
            last_metrics.update(learner.update(n_hl, n_ll))  # keep the latest HL and LL values
        if learner.next_policy_sync(env_steps - 1) <= env_steps:
            sync_policies(acting, learner.agent)

        if terminated or truncated:
            s = c.stats
            logger.log(env_steps, {"episode/return": s.ret, "episode/length": s.length,
                                   "episode/success": float(s.success), "episode/time_to_goal": s.time_to_goal})
            progress.last_return = s.ret
            c.episode += 1
            c.start(env, cfg.seed)
        else:
            c.obs = next_obs

        if env_steps % cfg.log_interval == 0:
            sps, ups = log_rates.rates(env_steps, total_updates())
            logger.log(env_steps, {**last_metrics, "rate/env_steps_per_s": sps, "rate/updates_per_s": ups,
                                   "schedule/warmup": float(learner.in_warmup(env_steps))})
        if cfg.eval_interval and env_steps % cfg.eval_interval == 0:
            last_eval = run_eval()
        if cfg.checkpoint_interval and env_steps % cfg.checkpoint_interval == 0:
            save_checkpoint()
        if env_steps == cfg.warmup_checkpoint_step:
            save_checkpoint(run_dir / WARMUP_CHECKPOINT_NAME)  # the fork point (fork_run)
        progress.maybe_report(env_steps, total_updates())

    if not (cfg.eval_interval and env_steps % cfg.eval_interval == 0):
        last_eval = run_eval()  # always finish with an evaluation of the final policies
    save_checkpoint()
    progress.maybe_report(env_steps, total_updates(), force=True)
    logger.close()
    elapsed = time.perf_counter() - t_start
    write(f"[{cfg.algo} {cfg.task}] done: {env_steps} env steps, {total_updates()} updates, {elapsed:.1f} s; "
          f"checkpoint {ckpt_path}")
    return {"env_steps": env_steps, "updates": total_updates(), "seconds": elapsed, "run_dir": str(run_dir),
            "checkpoint": str(ckpt_path), **last_eval, "learner": learner}
