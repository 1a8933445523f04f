"""collect_demos: valid dataset, data independent of the worker count, parameters from the YAML."""
import numpy as np
import pytest

from sim_bridge import demos
from sim_bridge.dataset import load_dataset
from sim_bridge.maze.layout import GENERATOR_VERSION, RandomMazeConfig, random_layout
from skill_critic_ros import config


def run(tmp_path, name, *args):
    out = tmp_path / name
    rc = demos.main(["--num-trajectories", "8", "--out", str(out), "--no-progress", *args])
    assert rc == 0
    return load_dataset(out)


def test_small_run_gives_valid_file_independent_of_workers(tmp_path, capsys):
    two = run(tmp_path, "w2.h5", "--workers", "2", "--seed", "3")
    out = capsys.readouterr().out
    assert "trajectories/s" in out and "success rate" in out
    one = run(tmp_path, "w1.h5", "--workers", "1", "--seed", "3")
    assert two.num_episodes == 8
    assert two.fingerprint() == one.fingerprint()
    np.testing.assert_array_equal(two.observations, one.observations)
    assert two.meta["env_name"] == "random_maze" and two.meta["seed"] == 3
    assert "right-angle" in two.meta["planner"]
    assert two.meta["layout_generator_version"] == GENERATOR_VERSION
    assert two.success.mean() >= 7 / 8
    # each episode starts in its own layout's start cell, and the layout is recoverable from the seed
    cfg = RandomMazeConfig(**two.meta["maze"])
    for i in range(two.num_episodes):
        ep = two.episode(i)
        lay = random_layout(ep["layout_seed"], cfg)
        assert lay.xy_to_cell(ep["observations"][0, :2]) == lay.start
        if ep["success"]:
            assert np.hypot(*(ep["observations"][-1, :2] - lay.cell_to_xy(lay.goal))) < 0.6
            assert ep["terminals"][-1] and not ep["timeouts"].any()
    other = run(tmp_path, "s4.h5", "--workers", "1", "--seed", "4")
    assert other.fingerprint() != one.fingerprint()


def test_ros_args_and_set_override_yaml(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("collect_demos:\n  ros__parameters:\n    max_steps: 40\n    tracker:\n      action_noise: 0.0\n")
    p = demos.parse_args(["--ros-args", "--params-file", str(f), "-p", "seed:=9"])
    assert p["max_steps"] == 40 and p["tracker.action_noise"] == 0.0 and p["seed"] == 9
    p = demos.parse_args(["--set", "maze.max_size=9", "--num-trajectories", "5"])
    assert p["maze.max_size"] == 9 and p["num_trajectories"] == 5
    ds = run(tmp_path, "short.h5", "--ros-args", "--params-file", str(f))
    assert ds.episode_lengths.max() <= 40
    assert ds.timeouts.sum() == (~ds.success).sum()


def test_yaml_defaults_cover_the_schema():
    values = config.defaults(demos.NODE, demos.SCHEMA)
    assert values["num_trajectories"] <= 1000 and values["workers"] == 2


@pytest.mark.parametrize("args, words", [
    (["--set", "workers=0"], "collect_demos.workers"),
    (["--set", "maze.min_size=12", "--set", "maze.max_size=8"], "maze.min_size"),
    (["--set", "no_such=1"], "unknown parameter"),
])
def test_bad_parameters_fail_naming_the_parameter(args, words, capsys):
    assert demos.main(args) == 2
    assert words in capsys.readouterr().err
