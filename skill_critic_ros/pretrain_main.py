"""`pretrain` executable: Stage 1 of Skill-Critic from a demonstration file.

    ros2 run skill_critic_ros pretrain --ros-args --params-file params/tasks/<task>.yaml -p epochs:=3
    python -m skill_critic_ros.pretrain_main --params-file F --set epochs=3

Parameters: defaults in params/pretrain.yaml (node name ``pretrain``), overlays with --params-file,
single values with ``-p name:=value`` (after --ros-args) or ``--set name=value``. It does not need a ROS
graph, so it is a plain process (no rclpy). Exit status: 0 done, 2 bad parameter or input, 130 on Ctrl-C
(the checkpoint of the last finished epoch stays valid: it is written atomically).
"""
from __future__ import annotations

import sys

from skill_critic_ros import config
from skill_critic_ros.core.pretrain import NODE_NAME, SCHEMA, pretrain

USAGE = __doc__.split("\n\n")[1]


def _help() -> str:
    lines = ["usage:", USAGE, "", "parameters (default from params/pretrain.yaml):"]
    try:
        defaults = config.defaults(NODE_NAME, SCHEMA)
    except Exception as e:  # still show the schema if the defaults file is broken
        defaults = {}
        lines.append(f"  (cannot read defaults: {e})")
    for p in SCHEMA:
        lines.append(f"  {p.name} = {defaults.get(p.name)!r}  [{p.allowed()}]  {p.description}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(_help())
        return 0
    try:
        files, overrides, rest = config.parse_ros_args(argv)
        if rest:
            raise config.ParamError(f"unexpected arguments {rest} (use --params-file F, --set name=value)")
        params = config.resolve(NODE_NAME, SCHEMA, files, overrides)
    except (config.ParamError, FileNotFoundError) as e:
        print(f"pretrain: {e}", file=sys.stderr)
        return 2
    try:
        result = pretrain(params)
    except KeyboardInterrupt:
        print("pretrain: interrupted", file=sys.stderr)
        return 130
    except (config.ParamError, ValueError, OSError) as e:
        print(f"pretrain: {e}", file=sys.stderr)
        return 2
    last = result.history[-1]
    first = result.history[0]
    nan = float("nan")
    val = (f"val VAE loss {first.get('val/vae', nan):.4f} -> {last.get('val/vae', nan):.4f} "
           f"(rec {last.get('val/rec', nan):.4f}), val prior KL {last.get('val/prior', nan):.4f}")
    print(
        f"pretrain: {len(result.history) - 1} epochs, {result.train_windows} train / {result.val_windows} val windows, "
        f"{val}, {result.seconds_per_epoch:.1f} s/epoch, {result.windows_per_second:.0f} windows/s; "
        f"checkpoint {result.checkpoint}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
