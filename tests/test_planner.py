"""Grid planner + right-angle PD tracker: success on random layouts, axis-aligned motion, replanning."""
import numpy as np
import pytest

from sim_bridge import make_env
from sim_bridge.maze.env import PointMazeEnv, RandomMazeEnv
from sim_bridge.maze.layout import builtin_layout, parse_layout, shortest_path
from sim_bridge.maze.planner import (RightAngleTracker, TrackerConfig, compress_path, plan_waypoints,
                                     run_planner_episode)

N_LAYOUTS = 100
# Measured: 1000 of 1000 random layouts (seeds 0..999) solved within 1500 steps with the default
# TrackerConfig (longest episode 1045 steps). 0.98 leaves room for changes in the generator.
MIN_SUCCESS = 0.98


def axis_aligned_fraction(vel: np.ndarray, min_speed: float = 0.5) -> float:
    """Fraction of moving steps whose speed along the major axis is >= 3x the speed along the other."""
    v = np.abs(vel[np.hypot(vel[:, 0], vel[:, 1]) > min_speed])
    if len(v) == 0:
        return 1.0
    return float(np.mean(v.max(axis=1) >= 3.0 * v.min(axis=1)))


@pytest.fixture(scope="module")
def random_episodes():
    env = RandomMazeEnv(max_episode_steps=1500)
    tracker = RightAngleTracker(TrackerConfig())
    return [run_planner_episode(env, tracker, seed, 1500, end_radius=0.3) for seed in range(N_LAYOUTS)]


def test_success_rate_on_random_layouts(random_episodes):
    rate = np.mean([ep["success"] for ep in random_episodes])
    assert rate >= MIN_SUCCESS, f"planner success {rate:.3f} on {N_LAYOUTS} random layouts"
    for ep in random_episodes:
        n = len(ep["actions"])
        assert ep["observations"].shape == (n, 20) and ep["rewards"].shape == (n,)
        # exactly one end flag, on the last step: terminal on success, timeout otherwise
        assert ep["terminals"].sum() + ep["timeouts"].sum() == 1
        assert (ep["terminals"][-1] if ep["success"] else ep["timeouts"][-1])
        assert np.all(np.abs(ep["actions"]) <= 1.0)


def test_motion_is_axis_aligned(random_episodes):
    fractions = [axis_aligned_fraction(ep["observations"][:, 2:4]) for ep in random_episodes]
    assert np.mean(fractions) >= 0.85  # measured 0.90 over 1000 layouts (corners are the rest)
    assert np.min(fractions) >= 0.6


def test_axis_metric_rejects_diagonal_motion():
    """Positive control: a straight-to-goal controller in an open room moves diagonally."""
    room = parse_layout("########\n#S.....#\n#......#\n#......#\n#......#\n#......#\n#.....G#\n########\n")
    env = PointMazeEnv(room, start_noise=0.0)
    obs, _ = env.reset(seed=0)
    vels = []
    for _ in range(150):
        obs, *_ = env.step(np.clip(2.0 * (env.goal_xy - obs[:2]) - 0.5 * obs[2:4], -1, 1))
        vels.append(obs[2:4])
    assert axis_aligned_fraction(np.array(vels)) < 0.3
    # ... while the right-angle tracker in the same room stays on the axes
    ep = run_planner_episode(env, RightAngleTracker(), 0, 1000, 0.3)
    assert ep["success"] and axis_aligned_fraction(ep["observations"][:, 2:4]) > 0.8


def test_waypoints_are_turning_cells_of_a_shortest_path():
    lay = builtin_layout("curvy_tunnel")
    path = shortest_path(lay.walls, lay.start, lay.goal)
    wps = plan_waypoints(lay, lay.start, lay.goal)
    assert wps[-1] == lay.goal and set(wps) <= set(path)
    prev = lay.start
    for w in wps:  # every leg is axis-aligned and runs through free cells
        assert w[0] == prev[0] or w[1] == prev[1]
        r0, r1 = sorted((prev[0], w[0]))
        c0, c1 = sorted((prev[1], w[1]))
        assert not lay.walls[r0:r1 + 1, c0:c1 + 1].any()
        prev = w
    assert compress_path([(1, 1), (1, 2), (1, 3), (2, 3)]) == [(1, 3), (2, 3)]


@pytest.mark.parametrize("task", ["diagonal_maze", "curvy_tunnel"])
def test_planner_solves_downstream_layouts_within_an_episode(task):
    env = make_env(task)
    ep = run_planner_episode(env, RightAngleTracker(), 0, 2000, end_radius=0.3)
    assert ep["success"]
    assert ep["rewards"].sum() >= 1  # reached the reward radius before the end
    assert len(ep["actions"]) < 1600  # measured ~1330 (diagonal) and ~1400 (tunnel) steps


def test_tracker_replans_after_being_pushed_off_the_path():
    lay = parse_layout("#######\n#S....#\n#.###.#\n#.....#\n#.###.#\n#....G#\n#######\n")
    env = PointMazeEnv(lay, start_noise=0.0)
    tracker = RightAngleTracker(TrackerConfig(action_noise=0.0))
    obs, _ = env.reset(seed=0)
    tracker.reset(lay, obs[:2])
    planned = [tuple(w) for w in tracker.waypoints]
    # teleport into a cell that is not on the planned path: the tracker must plan again from there
    off = next(c for c in lay.free_cells() if c not in set(shortest_path(lay.walls, lay.start, lay.goal)))
    obs, _ = env.reset_to(lay.cell_to_xy(off))
    tracker.act(obs)
    assert tracker.replans == 1 and [tuple(w) for w in tracker.waypoints] != planned
    for _ in range(800):
        obs, *_ = env.step(tracker.act(obs))
        if np.hypot(*(obs[:2] - env.goal_xy)) < 0.3:
            break
    assert np.hypot(*(obs[:2] - env.goal_xy)) < 0.3


def test_tracker_config_validation():
    with pytest.raises(ValueError, match="max_speed"):
        TrackerConfig(max_speed=9.0)
    with pytest.raises(RuntimeError, match="reset"):
        RightAngleTracker().act(np.zeros(20, np.float32))
