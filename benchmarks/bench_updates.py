"""Speed of the Stage 2 core: gradient updates/s against Stable-Baselines3 and CleanRL, env steps/s.

Set-up (once; a SEPARATE venv used by this benchmark only -- the project venv stays clean):

    python3.11 -m venv .bench-venv
    .bench-venv/bin/pip install torch==2.13.0 stable-baselines3 gymnasium   # torch pinned: CPU wheel
    .bench-venv/bin/pip install cleanrl        # optional; see "CleanRL" below

Run (from the repository root, project venv):

    .venv/bin/python benchmarks/bench_updates.py [--updates 300] [--repeats 3]

What is measured, all on ONE thread, batch 256, critics 256x256, obs 20 / action 2 (the maze):

* "ours: flat SAC"   -- ``Learner.update`` of algo=sac (replay sampling included), this core;
* "SB3 SAC"          -- ``stable_baselines3.SAC.train(gradient_steps=n)`` with net_arch [256, 256]
                        (replay sampling, entropy tuning and Polyak included), in .bench-venv;
* "CleanRL SAC"      -- the update loop of CleanRL's ``sac_continuous_action.py`` (q update every
                        step; actor + alpha updates every 2nd step, twice, as in its defaults;
                        Polyak by a parameter loop every step). The loop lives in that script's
                        ``__main__`` block, so it cannot be imported: it is re-implemented here
                        operation for operation, on CleanRL's own Actor/SoftQNetwork classes when the
                        ``cleanrl`` package is importable, else on equivalent classes written here;
* "ours: skill_critic LL / HL" -- the hierarchical updates with Stage 1's default sizes;
* "runner"           -- env steps/s of ``run_training`` on diagonal_maze (collection only, and with
                        the default update schedule).

Each variant runs in its own subprocess, one after the other, ``--repeats`` times interleaved; the
table reports the best repeat (the machine is shared: the best is the least disturbed) and the
median. Both wall-clock and process CPU time are shown. Also printed: the twin-critic fusion profile
that critics.py's docstring quotes.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH_PY = ROOT / ".bench-venv" / "bin" / "python"
OBS_DIM, ACT_DIM, BATCH, HIDDEN = 20, 2, 256, 256
FILL = 10_000


def _threads() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def _timed(fn, n: int) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    fn(n)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"per_s_wall": n / wall, "per_s_cpu": n / cpu, "ms_wall": 1e3 * wall / n, "ms_cpu": 1e3 * cpu / n}


# ----------------------------------------------------------------------------------------------------
# Workers (each runs in its own process)
# ----------------------------------------------------------------------------------------------------
def _maze_spec():
    sys.path.insert(0, str(ROOT))
    from sim_bridge.registry import make_env

    return make_env("diagonal_maze").spec


def _fill(learner, n: int = FILL) -> None:
    import numpy as np

    g = np.random.default_rng(0)
    spec = learner.spec
    for buf in (learner.replay_ll, learner.replay_hl):
        if buf is None:
            continue
        rows = {}
        for name, f in buf.fields.items():
            if name in ("obs", "next_obs"):
                rows[name] = g.uniform(spec.obs_low, spec.obs_high, (n, spec.obs_dim)).astype(np.float32)
            elif name == "k":
                rows[name] = g.integers(0, learner.H, n)
            elif name == "length":
                rows[name] = np.full(n, learner.H)
            elif name == "terminated":
                rows[name] = np.zeros(n, np.float32)
            else:
                rows[name] = g.uniform(-1, 1, (n, *f.shape)).astype(np.float32)
        buf.add_batch(rows)


def worker_ours(n: int, which: str) -> dict:
    _threads()
    sys.path.insert(0, str(ROOT))
    import torch

    from skill_critic_ros.core.algo import AlgoConfig, Learner
    from skill_critic_ros.core.skills import SkillModel, SkillModelConfig

    spec = _maze_spec()
    algo = "sac" if which == "sac" else "skill_critic"
    cfg = AlgoConfig.resolve(overrides=dict(algo=algo, critic_hidden=[HIDDEN, HIDDEN], actor_hidden=[HIDDEN, HIDDEN],
                                            batch_size_ll=BATCH, batch_size_hl=BATCH, replay_size_ll=FILL,
                                            replay_size_hl=FILL))
    sm = None
    if algo != "sac":
        torch.manual_seed(0)  # Stage 1 defaults (params/pretrain.yaml): decoder 4x128, prior 6x128
        sm = SkillModel(SkillModelConfig.from_spec(spec, decoder_hidden=(128,) * 4, prior_hidden=(128,) * 6)).eval()
    learner = Learner(cfg, spec, sm)
    _fill(learner)
    n_hl, n_ll = (1, 0) if which == "hl" else (0, 1)

    def run(m):
        for _ in range(m):
            learner.update(n_hl, n_ll)

    run(20)
    return _timed(run, n)


def worker_sb3(n: int) -> dict:
    _threads()
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    class Box(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action):
            return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}

    model = SAC("MlpPolicy", Box(), batch_size=BATCH, buffer_size=FILL, learning_starts=0, device="cpu", seed=0,
                policy_kwargs=dict(net_arch=[HIDDEN, HIDDEN]))
    model.set_logger(configure(None, []))
    rb, g = model.replay_buffer, np.random.default_rng(0)
    rb.observations[:] = g.uniform(-1, 1, rb.observations.shape)
    rb.next_observations[:] = g.uniform(-1, 1, rb.next_observations.shape)
    rb.actions[:] = g.uniform(-1, 1, rb.actions.shape)
    rb.rewards[:] = g.uniform(0, 1, rb.rewards.shape)
    rb.full = True

    def run(m):
        model.train(gradient_steps=m, batch_size=BATCH)

    run(20)
    return _timed(run, n)


def worker_cleanrl(n: int) -> dict:
    """CleanRL's sac_continuous_action update loop (see the module docstring), CleanRL defaults."""
    _threads()
    import numpy as np
    import torch
    import torch.nn.functional as F
    from torch import nn, optim

    try:
        from cleanrl.sac_continuous_action import Actor, SoftQNetwork  # CleanRL's own networks

        source = "cleanrl package networks"
    except Exception:  # package missing or its imports fail: equivalent networks (same layers)
        Actor = SoftQNetwork = None
        source = "networks re-created here"

    class Spaces:  # what CleanRL's networks read from their vector env
        class single_observation_space:
            shape = (OBS_DIM,)

        class single_action_space:
            shape = (ACT_DIM,)
            low, high = -np.ones(ACT_DIM, np.float32), np.ones(ACT_DIM, np.float32)

    if Actor is None:
        class SoftQNetwork(nn.Module):  # noqa: N801 -- same layers as CleanRL's
            def __init__(self, env):
                super().__init__()
                self.fc1, self.fc2, self.fc3 = nn.Linear(OBS_DIM + ACT_DIM, 256), nn.Linear(256, 256), nn.Linear(256, 1)

            def forward(self, x, a):
                x = F.relu(self.fc1(torch.cat([x, a], 1)))
                return self.fc3(F.relu(self.fc2(x)))

        class Actor(nn.Module):  # noqa: N801
            def __init__(self, env):
                super().__init__()
                self.fc1, self.fc2 = nn.Linear(OBS_DIM, 256), nn.Linear(256, 256)
                self.fc_mean, self.fc_logstd = nn.Linear(256, ACT_DIM), nn.Linear(256, ACT_DIM)

            def get_action(self, x):
                x = F.relu(self.fc2(F.relu(self.fc1(x))))
                mean, log_std = self.fc_mean(x), torch.tanh(self.fc_logstd(x))
                log_std = -5 + 0.5 * (2 - (-5)) * (log_std + 1)
                normal = torch.distributions.Normal(mean, log_std.exp())
                x_t = normal.rsample()
                y_t = torch.tanh(x_t)
                log_prob = (normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)).sum(1, keepdim=True)
                return y_t, log_prob, torch.tanh(mean)

    envs = Spaces()
    actor, qf1, qf2 = Actor(envs), SoftQNetwork(envs), SoftQNetwork(envs)
    qf1_target, qf2_target = SoftQNetwork(envs), SoftQNetwork(envs)
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    q_optimizer = optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=1e-3)
    actor_optimizer = optim.Adam(list(actor.parameters()), lr=3e-4)
    target_entropy = -float(ACT_DIM)
    log_alpha = torch.zeros(1, requires_grad=True)
    alpha = log_alpha.exp().item()
    a_optimizer = optim.Adam([log_alpha], lr=1e-3)
    gamma, tau, policy_frequency = 0.99, 0.005, 2
    try:
        from stable_baselines3.common.buffers import ReplayBuffer  # CleanRL uses SB3's buffer (cleanrl_utils)
        import gymnasium as gym

        rb = ReplayBuffer(FILL, gym.spaces.Box(-1, 1, (OBS_DIM,), np.float32), gym.spaces.Box(-1, 1, (ACT_DIM,), np.float32),
                          "cpu", handle_timeout_termination=False)
        g = np.random.default_rng(0)
        rb.observations[:] = g.uniform(-1, 1, rb.observations.shape)
        rb.next_observations[:] = g.uniform(-1, 1, rb.next_observations.shape)
        rb.actions[:] = g.uniform(-1, 1, rb.actions.shape)
        rb.rewards[:] = g.uniform(0, 1, rb.rewards.shape)
        rb.full = True
        sample = lambda: rb.sample(BATCH)  # noqa: E731
    except ImportError:
        raise SystemExit("CleanRL worker needs stable_baselines3 (its replay buffer) in the bench venv")

    state = {"step": 0, "alpha": alpha}

    def run(m):
        alpha = state["alpha"]
        for _ in range(m):
            state["step"] += 1
            global_step = state["step"]
            data = sample()
            with torch.no_grad():
                next_state_actions, next_state_log_pi, _ = actor.get_action(data.next_observations)
                qf1_next_target = qf1_target(data.next_observations, next_state_actions)
                qf2_next_target = qf2_target(data.next_observations, next_state_actions)
                min_qf_next_target = torch.min(qf1_next_target, qf2_next_target) - alpha * next_state_log_pi
                next_q_value = data.rewards.flatten() + (1 - data.dones.flatten()) * gamma * min_qf_next_target.view(-1)
            qf1_a_values = qf1(data.observations, data.actions).view(-1)
            qf2_a_values = qf2(data.observations, data.actions).view(-1)
            qf_loss = F.mse_loss(qf1_a_values, next_q_value) + F.mse_loss(qf2_a_values, next_q_value)
            q_optimizer.zero_grad()
            qf_loss.backward()
            q_optimizer.step()
            if global_step % policy_frequency == 0:
                for _ in range(policy_frequency):
                    pi, log_pi, _ = actor.get_action(data.observations)
                    min_qf_pi = torch.min(qf1(data.observations, pi), qf2(data.observations, pi))
                    actor_loss = ((alpha * log_pi) - min_qf_pi).mean()
                    actor_optimizer.zero_grad()
                    actor_loss.backward()
                    actor_optimizer.step()
                    with torch.no_grad():
                        _, log_pi, _ = actor.get_action(data.observations)
                    alpha_loss = (-log_alpha.exp() * (log_pi + target_entropy)).mean()
                    a_optimizer.zero_grad()
                    alpha_loss.backward()
                    a_optimizer.step()
                    alpha = log_alpha.exp().item()
            for param, target_param in zip(qf1.parameters(), qf1_target.parameters()):
                target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
            for param, target_param in zip(qf2.parameters(), qf2_target.parameters()):
                target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
        state["alpha"] = alpha

    run(20)
    out = _timed(run, n + n % 2)  # an even count: as many actor as critic updates
    out["note"] = source
    return out


def worker_runner(n: int, with_updates: bool) -> dict:
    """Env steps/s of run_training on diagonal_maze (skill_critic, random Stage 1 model)."""
    _threads()
    sys.path.insert(0, str(ROOT))
    import tempfile

    import torch

    from skill_critic_ros.core.algo import AlgoConfig
    from skill_critic_ros.core.runner import run_training
    from skill_critic_ros.core.skills import SkillModel, SkillModelConfig

    spec = _maze_spec()
    torch.manual_seed(0)
    sm = SkillModel(SkillModelConfig.from_spec(spec, decoder_hidden=(128,) * 4, prior_hidden=(128,) * 6)).eval()
    rates = dict(hl_updates_per_skill=1.0, ll_updates_per_step=0.1) if with_updates else dict(
        hl_updates_per_skill=0.0, ll_updates_per_step=0.0)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = AlgoConfig.resolve(overrides=dict(
            algo="skill_critic", total_steps=n, hl_warmup_steps=0, learning_starts=256, eval_interval=0,
            eval_episodes=0, checkpoint_interval=0, checkpoint_replay=False, tensorboard=False,
            progress_interval_s=0.0, run_dir=tmp, replay_size_ll=n, **rates))
        summary = run_training(cfg, skill_model=sm, write=lambda s: None)
    # the loop's own wall time (set-up excluded); CPU time is not separable from the set-up here
    return {"per_s_wall": n / summary["seconds"], "updates": summary["updates"]}


def worker_fusion(n: int) -> dict:
    """Forward+backward of a twin 256x256 critic loss: separate stacks vs batched matmul vs vmap."""
    _threads()
    import copy

    import torch
    from torch import nn
    from torch.func import functional_call, stack_module_state, vmap

    B, IN, H = BATCH, OBS_DIM + ACT_DIM, HIDDEN
    x, y = torch.randn(B, IN), torch.randn(B)
    mk = lambda: nn.Sequential(nn.Linear(IN, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, 1))  # noqa: E731
    q1, q2 = mk(), mk()
    ws = [torch.randn(2, a, b, requires_grad=True) for a, b in ((IN, H), (H, H), (H, 1))]
    bs = [torch.randn(2, 1, b, requires_grad=True) for b in (H, H, 1)]
    params, buffers = stack_module_state([q1, q2])
    params = {k: v.detach().requires_grad_() for k, v in params.items()}
    base = copy.deepcopy(q1).to("meta")

    def separate():
        (((q1(x).squeeze(-1) - y) ** 2).mean() + ((q2(x).squeeze(-1) - y) ** 2).mean()).backward()

    def bmm():
        h = torch.relu(torch.baddbmm(bs[0], x.expand(2, B, IN), ws[0]))
        h = torch.relu(torch.baddbmm(bs[1], h, ws[1]))
        ((torch.baddbmm(bs[2], h, ws[2]).squeeze(-1) - y) ** 2).mean(1).sum().backward()

    def vm():
        q = vmap(lambda p, b_, xx: functional_call(base, (p, b_), (xx,)), in_dims=(0, 0, None))(params, buffers, x)
        ((q.squeeze(-1) - y) ** 2).mean(1).sum().backward()

    out = {}
    for name, fn in (("separate", separate), ("bmm", bmm), ("vmap", vm)):
        for _ in range(10):
            fn()
        out[name] = _timed(lambda m: [fn() for _ in range(m)], n)["ms_cpu"]
    return out


WORKERS = {
    "ours_sac": lambda n: worker_ours(n, "sac"),
    "ours_ll": lambda n: worker_ours(n, "ll"),
    "ours_hl": lambda n: worker_ours(n, "hl"),
    "sb3": worker_sb3,
    "cleanrl": worker_cleanrl,
    "runner_collect": lambda n: worker_runner(n, False),
    "runner_train": lambda n: worker_runner(n, True),
    "fusion": worker_fusion,
}


# ----------------------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------------------
def _spawn(name: str, n: int, python: Path) -> dict | None:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    proc = subprocess.run([str(python), __file__, "--worker", name, "--n", str(n)], capture_output=True, text=True,
                          env=env, cwd=ROOT)
    if proc.returncode != 0:
        print(f"  [{name}] failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, default=300, help=argparse.SUPPRESS)
    ap.add_argument("--updates", type=int, default=300, help="timed gradient updates per repeat")
    ap.add_argument("--steps", type=int, default=6000, help="timed env steps per runner repeat")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(WORKERS[args.worker](args.n)))
        return 0

    have_bench = BENCH_PY.is_file()
    if not have_bench:
        print(f"note: {BENCH_PY} missing -- SB3/CleanRL columns skipped (see the set-up at the top of this file)")
    plan = [("ours_sac", sys.executable, args.updates)]
    if have_bench:
        plan += [("sb3", BENCH_PY, args.updates), ("cleanrl", BENCH_PY, args.updates)]
    plan += [("ours_ll", sys.executable, args.updates), ("ours_hl", sys.executable, args.updates),
             ("runner_collect", sys.executable, args.steps), ("runner_train", sys.executable, args.steps)]
    results: dict[str, list[dict]] = {name: [] for name, _, _ in plan}
    for r in range(args.repeats):  # interleaved, so slow phases of the shared machine hit every variant
        for name, py, n in plan:
            out = _spawn(name, n, Path(py))
            if out is not None:
                results[name].append(out)
        print(f"repeat {r + 1}/{args.repeats} done", flush=True)

    labels = {
        "ours_sac": "ours: flat SAC update", "sb3": "SB3 SAC update", "cleanrl": "CleanRL SAC update",
        "ours_ll": "ours: skill_critic LL update", "ours_hl": "ours: skill_critic HL update",
        "runner_collect": "runner: env steps (collect only)", "runner_train": "runner: env steps (default schedule)",
    }
    print(f"\n{'':38s} {'best /s (wall)':>15s} {'median /s':>10s} {'best /s (cpu)':>14s} {'ms/item':>9s}")
    best: dict[str, float] = {}
    for name, runs in results.items():
        if not runs:
            print(f"{labels[name]:38s} {'n/a':>15s}")
            continue
        walls = [x["per_s_wall"] for x in runs]
        note = f"  ({runs[0]['note']})" if "note" in runs[0] else ""
        if "per_s_cpu" in runs[0]:
            cpus = [x["per_s_cpu"] for x in runs]
            best[name] = max(cpus)
            cpu_cols = f"{max(cpus):14.1f} {1e3 / max(cpus):9.2f}"
        else:
            cpu_cols = f"{'-':>14s} {1e3 / max(walls):9.2f}"
        print(f"{labels[name]:38s} {max(walls):15.1f} {statistics.median(walls):10.1f} {cpu_cols}{note}")
    for other in ("sb3", "cleanrl"):
        if "ours_sac" in best and other in best:
            print(f"ratio ours / {labels[other].split(' SAC')[0]} (cpu, best): {best['ours_sac'] / best[other]:.2f}x")
    fusion = _spawn("fusion", 100, Path(sys.executable))
    if fusion:
        print("twin-critic fwd+bwd (ms, cpu): " + ", ".join(f"{k} {v:.2f}" for k, v in fusion.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
