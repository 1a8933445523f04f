"""Does the Stage 2 core learn what it should? Three small experiments, a table of returns (~3 min).

Toy task: the 2-D point mass of tests/stage2_helpers.py (60-step episodes) with a dense reward
-|pos - goal| per step. The Stage 1 model is hand-made so that the outcome is known in advance:

1. "useful skills": decoder m = z (a skill is a constant action direction), prior N(0, I).
   SPiRL must learn to pick the skill pointing at the goal.
2. "useless skills": decoder m = 0 (every skill stands still). SPiRL cannot improve; Skill-Critic's
   LL fine-tuning must (log_sigma_a = -1, delta_a = 50 leave it room), and the 'independent' Q^a
   target ablation (eq. Qatau everywhere) should learn more slowly than eq. Qat at skill ends.

    .venv/bin/python benchmarks/stage2_sanity.py
"""
from __future__ import annotations

import csv
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from skill_critic_ros.core.runner import run_training  # noqa: E402
from skill_critic_ros.core.skills import SkillModel, SkillModelConfig  # noqa: E402
from stage2_helpers import ToyPointEnv, tiny_cfg, toy_spec  # noqa: E402


class DenseToy(ToyPointEnv):
    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        return obs, float(-np.linalg.norm(self._pos - self._goal)), terminated, truncated, info


def skill_model(useful: bool) -> SkillModel:
    """Linear decoder m = z (useful) or m = 0 (useless); prior N(0, I)."""
    cfg = SkillModelConfig.from_spec(toy_spec(), H=4, nz=2, encoder_hidden=8, decoder_hidden=(), prior_hidden=())
    model = SkillModel(cfg).eval()
    with torch.no_grad():
        dec, prior = model.decoder.mlp.last_layer, model.prior.mlp.last_layer
        for layer in (dec, prior):
            layer.weight.zero_()
            layer.bias.zero_()
        if useful:
            nf = model.decoder.num_features
            dec.weight[0, nf] = dec.weight[1, nf + 1] = 1.0
    return model


def run(algo: str, useful: bool, steps: int, **kw) -> list[float]:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = tiny_cfg(algo, total_steps=steps, learning_starts=200, ll_updates_per_step=0.5, hl_updates_per_skill=2.0,
                       batch_size_hl=64, batch_size_ll=64, critic_hidden=[64, 64], actor_hidden=[64, 64],
                       eval_interval=1000, eval_episodes=5, log_interval=500, replay_size_ll=20000, run_dir=tmp, **kw)
        run_training(cfg, env=DenseToy(60), eval_env=DenseToy(60), skill_model=skill_model(useful), write=lambda s: None)
        with open(Path(tmp) / "metrics.csv") as f:
            returns = [float(r["eval/return"]) for r in csv.DictReader(f) if r.get("eval/return")]
    return returns


def main() -> int:
    rows = [
        ("useful skills, spirl", run("spirl", True, 4000, hl_warmup_steps=2000, delta_a=5.0)),
        ("useless skills, spirl", run("spirl", False, 4000, hl_warmup_steps=500)),
        ("useless skills, skill_critic", run("skill_critic", False, 5000, hl_warmup_steps=500, delta_a=50.0,
                                             log_sigma_a=-1.0)),
        ("useless skills, skill_critic independent", run("skill_critic", False, 5000, hl_warmup_steps=500,
                                                         delta_a=50.0, log_sigma_a=-1.0, qa_target="independent")),
    ]
    print(f"{'evaluation return every 1000 env steps':42s}")
    for name, rets in rows:
        print(f"{name:42s} " + " ".join(f"{r:7.1f}" for r in rets))
    return 0


if __name__ == "__main__":
    sys.exit(main())
