"""Does the HL critic believe what its own data shows? A check of finished Stage 2 runs (issue 6).

    .venv/bin/python benchmarks/critic_check.py runs/experiments/main/long/diagonal_maze/spirl_s2 ...

For each run (a run directory, or its ``checkpoint.pt``, saved with its replay buffers) it takes the
newest ``--last`` HL transitions of the replay buffer, i.e. the skills of the last episodes, and prints
one table row:

- how many HL transitions of the whole buffer, and of the newest ones, carry any reward;
- Q^z(s, z) of the final critic (the min of the twins) on those states and the skills taken there;
- the discounted return that actually followed them within their episode
  (sum_j gamma_z^j R_{t+j}, no bootstrap past the episode's end, so a lower bound of the true value);
- the largest return any policy could reach, H * max_step_reward / (1 - gamma_z) (``--max-step-reward``,
  1 for the mazes);
- alpha_z and the HL policy's KL to the skill prior on those states.

A critic far above the returns that followed, or above the largest possible return, overestimates.

A second table looks at the route: the way to the goal of the newest ``--route-episodes`` episodes of
the buffer that reached it (their HL transitions up to the first rewarded one). On those states it
compares Q^z of the skills that were taken there (and led to the goal) with Q^z of the final HL
policy's own choice (its squashed mean), and how often the critic ranks the policy's skill above the
route's. The policy is trained to maximise Q^z, so even a right critic ranks it a little higher (a
median gap below 1 in runs that keep reaching the goal, BENCHMARKS.md). A large gap while the policy
no longer reaches the goal means the critic values the policy's skills above the ones its data shows
working: the policy follows the critic's error.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def episode_ends(obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """True where a transition ends its episode's chain in the buffer: the next row does not continue from
    its next state (the last row always ends one)."""
    ends = np.ones(len(obs), bool)
    ends[:-1] = np.any(next_obs[:-1] != obs[1:], axis=1)
    return ends


def returns_within_episode(reward: np.ndarray, ends: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = R_t + gamma G_{t+1}, restarting after every episode end (no bootstrap)."""
    out = np.zeros(len(reward))
    acc = 0.0
    for i in range(len(reward) - 1, -1, -1):
        acc = reward[i] + (0.0 if ends[i] else gamma * acc)
        out[i] = acc
    return out


def route_rows(reward: np.ndarray, ends: np.ndarray, episodes: int) -> tuple[np.ndarray, int]:
    """(row indices of the way to the goal, episodes used): for the newest ``episodes`` episodes with
    any reward, their rows from the episode's start up to and including its first rewarded row."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    start = np.r_[0, np.flatnonzero(ends)[:-1] + 1]
    stop = np.flatnonzero(ends) + 1
    rows = []
    for a, b in zip(start[::-1], stop[::-1]):
        hit = np.flatnonzero(reward[a:b] > 0)
        if len(hit):
            rows.append(np.arange(a, a + hit[0] + 1))
            if len(rows) == episodes:
                break
    return (np.concatenate(rows[::-1]) if rows else np.zeros(0, int)), len(rows)


def open_run(path: Path, overrides: dict | None = None):
    """(checkpoint path, state, AlgoConfig, a Learner built from it, HL replay state) of a finished run;
    ``overrides`` change parameters of its config. The Learner has the run's initial networks: load
    ``state["learner"]`` for its final ones. ValueError if the run kept no HL replay contents."""
    from skill_critic_ros.core.algo import AlgoConfig, Learner
    from skill_critic_ros.core.io import safe_torch_load
    from skill_critic_ros.core.runner import CHECKPOINT_NAME, load_skill_model, make_task_env

    ckpt = path / CHECKPOINT_NAME if path.is_dir() else path
    state = safe_torch_load(ckpt)
    cfg = AlgoConfig.from_params({**AlgoConfig.saved_config(state["config"]), **(overrides or {})})
    rep = state["learner"].get("replay_hl")
    if rep is None or not rep.get("has_contents"):
        raise ValueError(f"{ckpt}: no HL replay contents (a hierarchical run with checkpoint_replay: true)")
    env = make_task_env(cfg)
    return ckpt, state, cfg, Learner(cfg, env.spec, load_skill_model(cfg, env.spec)), rep


def check_run(path: Path, last: int, max_step_reward: float, route_episodes: int = 20) -> dict:
    from skill_critic_ros.core.distributions import diag_gaussian_kl
    from skill_critic_ros.core.targets import return_bound

    ckpt, state, cfg, learner, rep = open_run(path)
    if rep["total_added"] != rep["size"]:
        raise ValueError(f"{ckpt}: the HL replay has wrapped; its rows are no longer in insertion order")
    d = rep["data"]
    n = rep["size"]
    reward = d["reward"].numpy()
    ends = episode_ends(d["obs"].numpy(), d["next_obs"].numpy())
    g = returns_within_episode(reward, ends, cfg.gamma_z)
    learner.load_state_dict(state["learner"])
    hl = learner.hl
    sl = slice(max(0, n - last), n)
    rows, n_route = route_rows(reward, ends, route_episodes)
    idx = torch.as_tensor(rows, dtype=torch.long)
    with torch.no_grad():
        q = hl.critic.min_q(d["obs"][sl], d["z"][sl]).numpy()
        _, mu, log_std = hl.policy.sample(d["obs"][sl], None, deterministic=True)
        kl = diag_gaussian_kl(mu, log_std, *hl.prior_dist(d["obs"][sl])).numpy()
        z_policy, _, _ = hl.policy.sample(d["obs"][idx], None, deterministic=True)  # squash(mean)
        q_taken = hl.critic.min_q(d["obs"][idx], d["z"][idx]).numpy()
        q_policy = hl.critic.min_q(d["obs"][idx], z_policy).numpy()
    H = learner.H
    route = {"route_episodes": n_route, "route_rows": len(rows)}
    if len(rows):
        gap = q_policy - q_taken
        route.update(q_taken=float(q_taken.mean()), q_policy=float(q_policy.mean()), g_route=float(g[rows].mean()),
                     policy_preferred=float((gap > 0).mean()), gap_quartiles=np.percentile(gap, [25, 50, 75]).tolist())
    return {
        "run": str(path), "algo": cfg.algo, "seed": cfg.seed, "env_steps": int(state["env_steps"]), "n": n,
        "rewarded": int((reward > 0).sum()), "last": sl.stop - sl.start, "rewarded_last": int((reward[sl] > 0).sum()),
        "q": float(q.mean()), "g": float(g[sl].mean()), "bound": return_bound(max_step_reward, cfg.gamma_z, H),
        "alpha_z": float(hl.alpha), "kl_z": float(kl.mean()), **route,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or checkpoint.pt files")
    ap.add_argument("--last", type=int, default=2000, help="the newest HL transitions to check (default 2000)")
    ap.add_argument("--max-step-reward", type=float, default=1.0, help="largest reward of one env step")
    ap.add_argument("--route-episodes", type=int, default=20,
                    help="the newest episodes that reached the goal, whose way there the route table checks")
    args = ap.parse_args(argv)
    if args.last < 1 or args.route_episodes < 1:
        ap.error("--last and --route-episodes must be >= 1")
    torch.set_num_threads(1)
    results = [check_run(path, args.last, args.max_step_reward, args.route_episodes) for path in args.runs]
    print("| run | algo | seed | env steps | rewarded HL transitions (all) | rewarded (newest) | "
          "Q^z on the newest (mean) | return that followed (mean) | largest possible return | alpha_z / KL_z |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['run']} | {r['algo']} | {r['seed']} | {r['env_steps']} | {r['rewarded']} of {r['n']} | "
              f"{r['rewarded_last']} of {r['last']} | {r['q']:.0f} | {r['g']:.1f} | {r['bound']:.0f} | "
              f"{r['alpha_z']:.3g} / {r['kl_z']:.1f} |")
    print("\n| run | episodes at the goal used | route HL transitions | Q^z of the skills taken (mean) | "
          "Q^z of the policy's skills (mean) | return that followed (mean) | policy's skill ranked higher | "
          "Q^z(policy's) - Q^z(taken): quartiles |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        if r["route_rows"]:
            print(f"| {r['run']} | {r['route_episodes']} | {r['route_rows']} | {r['q_taken']:.0f} | "
                  f"{r['q_policy']:.0f} | {r['g_route']:.1f} | {100 * r['policy_preferred']:.0f} % | "
                  + " / ".join(f"{x:.1f}" for x in r["gap_quartiles"]) + " |")
        else:
            print(f"| {r['run']} | 0 | 0 | - | - | - | - | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
