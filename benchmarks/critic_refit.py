"""Refit a fresh HL learner on a finished run's HL replay buffer, offline (issue 6's overestimation hunt).

    .venv/bin/python benchmarks/critic_refit.py runs/experiments/fork/long/diagonal_maze/skill_critic_warmup300k_s3
    .venv/bin/python benchmarks/critic_refit.py RUN --frozen-policy      # Q^z of the skill prior only
    .venv/bin/python benchmarks/critic_refit.py RUN --set gamma_z=0.9    # the run's config, one value changed

The HL's SAC update (hl.py, the same code as in training) runs ``--updates`` times on the fixed buffer,
starting from the run's initial networks (HL policy = skill prior, a new critic). Every ``--every``
updates it prints a table row: mean Q^z and target of the batch, KL_z and alpha_z. With
``--frozen-policy`` only the critic learns (the policy stays the prior: policy evaluation). A Q^z that
grows without bound on a buffer with almost no reward, while the frozen-policy refit stays flat, points
at the policy improvement step exploiting the critic, not at the target formula.
"""
from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.critic_check import open_run  # noqa: E402


def refit(run: Path, updates: int, every: int, frozen_policy: bool, write=print, overrides: dict | None = None
          ) -> list[dict]:
    ckpt, _, cfg, learner, rep = open_run(run, overrides)  # the run's initial networks, its final replay
    learner.replay_hl.load_state_dict(rep)
    hl = learner.hl
    if frozen_policy:  # the update's own computation with only the critic stepped (SoftActorCritic.optimise)
        hl.optimise = functools.partial(hl.optimise, critic_only=True)
    rows = []
    write(f"refit on {len(learner.replay_hl)} HL transitions of {ckpt} "
          f"({'policy frozen at the prior' if frozen_policy else 'policy, critic and alpha_z'}"
          f"{'; ' + ', '.join(f'{k}={v}' for k, v in overrides.items()) if overrides else ''}):")
    write("| updates | Q^z (batch mean) | target | KL_z | alpha_z |")
    write("|---|---|---|---|---|")
    for i in range(1, updates + 1):
        m = hl.update(learner.replay_hl.sample(cfg.batch_size_hl))
        if i % every == 0 or i == updates:
            row = {"updates": i, **{k: float(m[f"hl/{k}"]) for k in ("q", "target", "kl", "alpha")}}
            rows.append(row)
            write(f"| {i} | {row['q']:.3f} | {row['target']:.3f} | {row['kl']:.3f} | {row['alpha']:.3g} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a run directory or its checkpoint.pt")
    ap.add_argument("--updates", type=int, default=12000)
    ap.add_argument("--every", type=int, default=2000)
    ap.add_argument("--frozen-policy", action="store_true", help="train the critic only (policy = skill prior)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="change a trainer parameter of the run's config for the refit (repeatable)")
    args = ap.parse_args(argv)
    from skill_critic_ros.config import parse_value

    overrides = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set expects NAME=VALUE, got {item!r}")
        overrides[name.strip()] = parse_value(value)
    torch.set_num_threads(1)
    refit(args.run, args.updates, args.every, args.frozen_policy, overrides=overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
