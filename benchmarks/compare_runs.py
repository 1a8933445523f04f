"""Are two training runs the same run? Compares their ``metrics.csv`` values and learner checkpoints.

    .venv/bin/python benchmarks/compare_runs.py RUN_A RUN_B [--until-step N] [--metrics-only]

Used for the ``ros-graph`` row of BENCHMARKS.md (the trainer node's run against its in-process twin)
and for "Skill-Critic's HL warm-up is SPiRL's" (``--until-step`` = the warm-up, ``--prefix hl/``).

- metrics: every logged value of the columns both files have, at the steps both have (up to
  ``--until-step``), compared as the strings the CSV holds, so equal means bit-identical floats.
  Wall-clock and rate columns (``wall_time``, ``rate/*``) are left out: they measure the machine; so
  are the ``schedule/*`` flags, which differ between algorithms by definition.
- checkpoint: every tensor of ``learner`` in both ``checkpoint.pt`` files (networks, optimisers,
  temperatures, replay buffers), compared with ``torch.equal``; the ``config`` (paths differ) is left out.

Prints a table and exits 0 when everything compared is identical, 1 otherwise, 2 on bad input.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SKIPPED_COLUMNS = ("wall_time",)
SKIPPED_PREFIXES = ("rate/", "schedule/")  # the machine's speed; the schedule's flags (differ by algorithm)


def read_rows(path: Path) -> dict[str, dict[str, str]]:
    """metrics.csv -> {step: {column: value string}} (empty cells dropped)."""
    with open(path, newline="") as f:
        return {r["step"]: {k: v for k, v in r.items() if k != "step" and v not in ("", None)}
                for r in csv.DictReader(f)}


def compare_metrics(a: Path, b: Path, until_step: float | None = None, prefix: str = "") -> tuple[int, list[str]]:
    """(values compared, differences as 'step column: a != b')."""
    ra, rb = read_rows(a), read_rows(b)
    n, diffs = 0, []
    for step in sorted(set(ra) & set(rb), key=float):
        if until_step is not None and float(step) > until_step:
            continue
        for col in sorted(set(ra[step]) & set(rb[step])):
            if col in SKIPPED_COLUMNS or col.startswith(SKIPPED_PREFIXES) or not col.startswith(prefix):
                continue
            n += 1
            if ra[step][col] != rb[step][col]:
                diffs.append(f"step {step} {col}: {ra[step][col]} != {rb[step][col]}")
    return n, diffs


def tensors(obj, path: str = "") -> dict:
    """Flatten nested dicts / lists of a checkpoint into {path: tensor or plain value}."""
    import torch

    out: dict = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(tensors(v, f"{path}.{k}" if path else str(k)))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out.update(tensors(v, f"{path}[{i}]"))
    elif isinstance(obj, torch.Tensor):
        out[path] = obj
    return out


def compare_checkpoints(a: Path, b: Path) -> tuple[int, list[str]]:
    """(tensors compared, differences) over the ``learner`` of two checkpoints."""
    import torch

    from skill_critic_ros.core.io import safe_torch_load

    la, lb = (dict(safe_torch_load(p)["learner"]) for p in (a, b))
    for state in (la, lb):
        state.pop("config", None)
    ta, tb = tensors(la), tensors(lb)
    diffs = [f"only in one checkpoint: {k}" for k in sorted(set(ta) ^ set(tb))]
    shared = sorted(set(ta) & set(tb))
    diffs += [k for k in shared if not (ta[k].dtype == tb[k].dtype and torch.equal(ta[k], tb[k]))]
    return len(shared), diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/compare_runs.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("--until-step", type=float, help="compare metrics only up to this env step")
    ap.add_argument("--prefix", default="", help="compare only metrics columns starting with this (e.g. hl/)")
    ap.add_argument("--metrics-only", action="store_true", help="do not compare the checkpoints")
    ap.add_argument("--show", type=int, default=5, help="differences listed per part")
    args = ap.parse_args(argv)
    a, b = Path(args.run_a), Path(args.run_b)
    for d in (a, b):
        if not (d / "metrics.csv").is_file():
            print(f"compare_runs: {d} has no metrics.csv", file=sys.stderr)
            return 2
    parts = [("metrics.csv values", *compare_metrics(a / "metrics.csv", b / "metrics.csv", args.until_step,
                                                      args.prefix))]
    if not args.metrics_only:
        if not ((a / "checkpoint.pt").is_file() and (b / "checkpoint.pt").is_file()):
            print("compare_runs: a checkpoint.pt is missing (use --metrics-only)", file=sys.stderr)
            return 2
        parts.append(("learner tensors in checkpoint.pt", *compare_checkpoints(a / "checkpoint.pt",
                                                                            b / "checkpoint.pt")))
    print(f"| {a} vs {b} | compared | identical | differ |")
    print("|---|---:|---:|---:|")
    for name, n, diffs in parts:
        print(f"| {name} | {n} | {n - len(diffs)} | {len(diffs)} |")
    for name, _, diffs in parts:
        for d in diffs[: args.show]:
            print(f"  {name}: {d}")
    same = all(not diffs and n > 0 for _, n, diffs in parts)
    print("identical" if same else "NOT identical")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
