"""Plain CLI of the in-process Stage 2 runner (no ROS needed).

    python -m skill_critic_ros.train_main --params-file params/tasks/diagonal_maze.yaml --set algo=spirl
    python -m skill_critic_ros.train_main --params-file params/tasks/diagonal_maze.yaml --set resume=true
    python -m skill_critic_ros.train_main ... --set resume=true --fork-from OTHER_RUN/checkpoint_warmup.pt

``--fork-from`` starts a skill_critic run at another skill_critic run's warm-up checkpoint
(``warmup_checkpoint``), with this run's LL settings, or a spirl run there (it continues the warm-up as
SPiRL, the HL alone), or a reskill run (its HL, and a fresh residual LL trained from there)
(``skill_critic_ros.core.runner.fork_run``); if ``run_dir`` already holds a
checkpoint and ``resume`` is true, that checkpoint is continued instead (the fork was made earlier).
A skill_critic run with a longer ``hl_warmup_steps`` than the source's extends its warm-up (the run with
that warm-up from step 0, bit for bit).
``--fork-allow delta_z[,gamma_z,max_step_reward]`` lets the fork change these HL settings too
(``runner.DIAGNOSTIC_CHANGES``): a diagnostic that continues a warm-up made under other HL settings.

Parameters: params/trainer.yaml (defaults), then each ``--params-file`` (ROS format; sections
``trainer`` and ``/**``), then ``--set name=value`` (or ``--ros-args -p name:=value``). Schema,
descriptions and ranges: ``skill_critic_ros.core.algo.TRAINER_SCHEMA`` (``--help`` lists them).
"""
from __future__ import annotations

import signal
import sys

from skill_critic_ros.config import ParamError, parse_ros_args


def _usage() -> str:
    from skill_critic_ros.core.algo import TRAINER_SCHEMA

    lines = [__doc__.strip(), "", "Parameters:"]
    for p in TRAINER_SCHEMA:
        lines.append(f"  {p.name:<26} {p.description} ({p.allowed()})")
    return "\n".join(lines)


def _take_option(rest: list[str], flag: str) -> tuple[str | None, list[str]]:
    """(the value after ``flag`` in ``rest``: None if the flag is absent, "" if it has no value, ``rest``
    without the two)."""
    if flag not in rest:
        return None, rest
    i = rest.index(flag)
    return (rest[i + 1] if i + 1 < len(rest) else ""), rest[:i] + rest[i + 2:]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        files, overrides, rest = parse_ros_args(argv)
    except ParamError as e:
        print(f"train_main: {e}", file=sys.stderr)
        return 2
    if "-h" in rest or "--help" in rest:
        print(_usage())
        return 0
    fork_from, rest = _take_option(rest, "--fork-from")
    allow_text, rest = _take_option(rest, "--fork-allow")
    if fork_from == "":
        print("train_main: --fork-from needs a checkpoint path", file=sys.stderr)
        return 2
    if allow_text == "" or (allow_text is not None and fork_from is None):
        print("train_main: --fork-allow needs parameter names (NAME[,NAME]) and --fork-from", file=sys.stderr)
        return 2
    allow = frozenset(n.strip() for n in (allow_text or "").split(",") if n.strip())
    if rest:
        print(f"train_main: unexpected arguments {rest} (use --params-file F and --set name=value)", file=sys.stderr)
        return 2
    import dataclasses
    from pathlib import Path

    from skill_critic_ros.core.algo import AlgoConfig
    from skill_critic_ros.core.io import CheckpointError
    from skill_critic_ros.core.runner import CHECKPOINT_NAME, fork_run, run_training

    # A process started in the background by a non-interactive shell (`cmd &`, nohup) inherits SIGINT
    # ignored, and Python keeps it so: Ctrl-C and the harness's SIGINT would not stop the run. Take it.
    signal.signal(signal.SIGINT, signal.default_int_handler)

    try:
        cfg = AlgoConfig.resolve(files, overrides)
    except (ParamError, ValueError, FileNotFoundError) as e:
        print(f"train_main: {e}", file=sys.stderr)
        return 2
    if fork_from is not None and not (cfg.resume and (Path(cfg.path("run_dir")) / CHECKPOINT_NAME).is_file()):
        try:
            fork_run(fork_from, cfg, allow=allow)
        except (CheckpointError, OSError) as e:
            print(f"train_main: --fork-from {fork_from}: {e}", file=sys.stderr)
            return 2
        cfg = dataclasses.replace(cfg, resume=True)
    try:
        summary = run_training(cfg)
    except KeyboardInterrupt:
        print("train_main: interrupted (the last periodic checkpoint can be resumed with --set resume=true)",
              file=sys.stderr)
        return 130
    keys = ("env_steps", "updates", "seconds", "eval/return", "eval/success", "eval/time_to_goal")
    print(" ".join(f"{k}={summary[k]:.4g}" if isinstance(summary.get(k), float) else f"{k}={summary.get(k)}"
                   for k in keys if k in summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
