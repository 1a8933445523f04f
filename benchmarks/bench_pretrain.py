"""Stage 1 throughput on this machine: time per epoch and windows/s of the default pretrain config.

    .venv/bin/python benchmarks/bench_pretrain.py [--dataset data/demos.h5] [--steps 200] [--threads 1 2]

For each thread count: trains ``--steps`` gradient steps with the defaults of params/pretrain.yaml
(batch 128, H = 10, default network sizes), measures training windows/s and one validation pass, and
extrapolates the time of one full epoch (one pass over the training windows). Prints a table. Not a test.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from skill_critic_ros import config  # noqa: E402
from skill_critic_ros.core.pretrain import NODE_NAME, SCHEMA, pretrain, spec_for_dataset  # noqa: E402


def main() -> int:
    defaults = config.defaults(NODE_NAME, SCHEMA)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=defaults["dataset"])
    ap.add_argument("--steps", type=int, default=200, help="gradient steps timed per configuration")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[defaults["batch_size"]])
    args = ap.parse_args()
    if not Path(args.dataset).is_file():
        print(f"dataset {args.dataset} not found: collect it first (python -m sim_bridge.demos --out {args.dataset})")
        return 2
    from sim_bridge.dataset import load_dataset

    t0 = time.perf_counter()
    ds = load_dataset(args.dataset)
    spec = spec_for_dataset(ds)
    load_s = time.perf_counter() - t0
    print(f"dataset {args.dataset}: {ds.num_episodes} episodes, {ds.num_steps} steps (load {load_s:.2f} s)")
    print(f"defaults: H={defaults['H']} nz={defaults['nz']} decoder {defaults['decoder_layers']}x{defaults['decoder_units']} "
          f"prior {defaults['prior_layers']}x{defaults['prior_units']} LSTM {defaults['encoder_units']} "
          f"optimizer {defaults['optimizer']}\n")
    header = f"{'threads':>7} {'batch':>6} {'windows/s':>10} {'ms/step':>8} {'val pass s':>10} {'train windows':>13} {'s/epoch':>8}"
    print(header)
    print("-" * len(header))
    for threads in args.threads:
        for batch in args.batch_sizes:
            with tempfile.TemporaryDirectory() as tmp:
                params = dict(defaults, dataset=args.dataset, output_dir=tmp, epochs=1, steps_per_epoch=args.steps,
                              batch_size=batch, num_threads=threads, progress=False)
                params = config.validate(NODE_NAME, SCHEMA, params)
                t1 = time.perf_counter()
                res = pretrain(params, dataset=ds, spec=spec, log=False)
                total = time.perf_counter() - t1
            train_s = res.seconds_per_epoch
            other_s = max(total - train_s, 0.0)  # 2 validation passes + checkpoint + setup
            epoch_s = res.train_windows / res.windows_per_second + other_s / 2
            print(f"{threads:>7} {batch:>6} {res.windows_per_second:>10.0f} {1000 * train_s / args.steps:>8.2f} "
                  f"{other_s / 2:>10.2f} {res.train_windows:>13} {epoch_s:>8.1f}")
    print(f"\ns/epoch = train windows / windows/s + one validation pass ({defaults['val_windows']} windows); "
          f"default epochs = {defaults['epochs']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
