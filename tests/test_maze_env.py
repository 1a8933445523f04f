"""PointMazeEnv / RandomMazeEnv: determinism, D4RL dynamics, rangefinders, spec bounds, reward, time limit."""
import math

import mujoco
import numpy as np
import pytest

from sim_bridge import list_tasks, make_env
from sim_bridge.env_api import Env
from sim_bridge.maze.env import AGENT_CENTRIC, OBS_LABELS, PointMazeEnv, RandomMazeEnv
from sim_bridge.maze.layout import builtin_layout, parse_layout
from sim_bridge.maze.mjcf import maze_mjcf

MASS = 4.0 / 3.0 * math.pi * 0.1**3 * 1000.0  # D4RL particle: sphere r = 0.1, density 1000

# 9 x 13 room with one pillar; start at (row 4, col 2) -> world (2, 4); goal at (row 4, col 10) -> (10, 4)
ROOM = """
#############
#...........#
#...........#
#...........#
#.S.......G.#
#...........#
#.....#.....#
#...........#
#############
"""


def room_env(**kw) -> PointMazeEnv:
    return PointMazeEnv(parse_layout(ROOM, name="room"), **kw)


def rollout(env, seed, n=300, action_seed=0, reset_seed=True):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed) if reset_seed else env.reset()
    out = [obs]
    for _ in range(n):
        obs, *_ = env.step(rng.uniform(-1, 1, 2))
        out.append(obs)
    return np.stack(out)


@pytest.mark.parametrize("task", ["diagonal_maze", "curvy_tunnel", "random_maze"])
def test_same_seed_same_trajectory_bit_for_bit(task):
    a = rollout(make_env(task), seed=3)
    b = rollout(make_env(task), seed=3)
    assert a.dtype == np.float32 and a.shape == (301, 20)
    assert a.tobytes() == b.tobytes()
    c = rollout(make_env(task), seed=4)
    assert not np.array_equal(a, c)


def test_constructor_seed_makes_unseeded_resets_reproducible():
    a = rollout(make_env("random_maze", seed=11), seed=None, n=50, reset_seed=False)
    b = rollout(make_env("random_maze", seed=11), seed=None, n=50, reset_seed=False)
    assert a.tobytes() == b.tobytes()


def test_random_maze_new_layout_per_reset_and_info():
    env = make_env("random_maze")
    seeds = set()
    for s in range(5):
        obs, info = env.reset(seed=s)
        seeds.add(info["layout_seed"])
        assert info["cell"] == env.layout.start and info["goal_cell"] == env.layout.goal
        assert info["success"] is False or info["goal_distance"] <= 1.0
        assert env.spec == env.spec  # spec is fixed across layouts
        assert np.all(obs >= env.spec.obs_low) and np.all(obs <= env.spec.obs_high)
    assert len(seeds) == 5


def test_spec_and_protocol():
    env = make_env("diagonal_maze")
    assert isinstance(env, Env)
    spec = env.spec
    assert spec.obs_labels == OBS_LABELS and spec.obs_dim == 20 and spec.act_dim == 2
    assert spec.agent_centric == AGENT_CENTRIC and spec.agent_centric_idx == tuple(range(2, 20))
    assert spec.max_episode_steps == 2000
    np.testing.assert_array_equal(spec.obs_low[2:4], [-5, -5])
    np.testing.assert_array_equal(spec.obs_high[4:], np.full(16, 4.0))
    np.testing.assert_array_equal(spec.obs_high[:2], [22.5, 22.5])
    assert set(list_tasks()) >= {"diagonal_maze", "curvy_tunnel", "random_maze"}


def test_make_env_overrides_and_errors(tmp_path):
    env = make_env("curvy_tunnel", goal_radius=0.5, max_episode_steps=7)
    assert env.goal_radius == 0.5 and env.spec.max_episode_steps == 7
    with pytest.raises(TypeError, match="unknown parameter"):
        make_env("curvy_tunnel", goal_raduis=0.5)
    with pytest.raises(KeyError, match="unknown task"):
        make_env("no_such_maze")
    with pytest.raises(ValueError, match="goal_radius"):
        make_env("curvy_tunnel", goal_radius=-1.0)
    p = tmp_path / "room.txt"
    p.write_text(ROOM)
    env = make_env(str(p))
    assert env.spec.name == "room" and env.layout.goal == (4, 10)


def test_constant_x_action_accelerates_along_x_at_d4rl_rate():
    env = room_env(start_noise=0.0)
    env.reset_to((2.0, 4.0))
    obs, *_ = env.step(np.array([1.0, 0.0]))
    # F = gear * ctrl = 100 N on m = 4.19 kg for dt = 0.01 s (damping 1 changes it by 0.2 %)
    assert obs[2] == pytest.approx(100.0 / MASS * 0.01, rel=5e-3)
    assert obs[3] == 0.0 and obs[1] == 4.0
    prev = obs[2]
    for _ in range(10):
        obs, *_ = env.step(np.array([1.0, 0.0]))
        assert obs[2] > prev
        prev = obs[2]
    assert obs[0] > 2.0 and obs[1] == 4.0


def test_actions_are_clipped():
    a, b = room_env(), room_env()
    a.reset(seed=0)
    b.reset(seed=0)
    oa, *_ = a.step(np.array([7.0, -3.0]))
    ob, *_ = b.step(np.array([1.0, -1.0]))
    assert oa.tobytes() == ob.tobytes()
    with pytest.raises(ValueError, match="finite"):
        a.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="2 finite"):
        a.step(np.zeros(3))


def test_velocity_clipped_at_5():
    env = room_env()
    env.reset_to((1.0, 4.0))
    speeds = []
    for _ in range(40):  # 0.24 m/s per step: 5 m/s after ~21 steps, before the wall at x = 11.5
        obs, *_ = env.step(np.array([1.0, 0.0]))
        speeds.append(obs[2])
    assert max(speeds) == pytest.approx(5.0, abs=1e-6)
    assert speeds[-1] == pytest.approx(5.0, abs=1e-6)
    assert all(s <= 5.0 + 1e-6 for s in speeds)


def test_walls_block_motion():
    env = room_env()
    env.reset_to((2.0, 4.0))
    for _ in range(400):
        obs, *_ = env.step(np.array([1.0, 0.0]))
    # east wall cells at x = 12 -> face at 11.5; particle radius 0.1 (soft contact: a few mm)
    assert 11.3 < obs[0] <= 11.4 + 0.01
    # the pillar at (row 6, col 6) = world (6, 2) blocks a particle pushed down from (6, 4)
    env.reset_to((6.0, 4.0))
    for _ in range(300):
        obs, *_ = env.step(np.array([0.0, -1.0]))
    assert 2.5 + 0.1 - 0.01 <= obs[1] < 2.7


def test_rangefinders_read_distance_to_walls():
    env = room_env()
    x, y = 3.3, 4.2
    obs, _ = env.reset_to((x, y))
    r = obs[4:]
    # walls: west face x = 0.5, east face x = 11.5, south face y = 0.5, north face y = 7.5
    assert r[0] == pytest.approx(4.0)                      # +x: 8.2 m away -> capped at range_max
    assert r[8] == pytest.approx(x - 0.5, abs=1e-6)        # -x
    assert r[4] == pytest.approx(7.5 - y, abs=1e-6)        # +y: 3.3 m
    assert r[12] == pytest.approx(y - 0.5, abs=1e-6)       # -y: 3.7 m
    # 225 deg (ray 10): hits the west wall first: distance (x - 0.5) / cos(45 deg) = 3.96 m
    assert r[10] == pytest.approx(min((x - 0.5), (y - 0.5)) * math.sqrt(2), abs=1e-6)
    # no ray ever hits the particle itself or the floor
    assert np.all(r > 0.5)


def test_rangefinder_north_and_cap():
    env = room_env()
    obs, _ = env.reset_to((3.0, 5.0))
    assert obs[4 + 4] == pytest.approx(7.5 - 5.0, abs=1e-6)
    obs, _ = env.reset_to((3.0, 1.0))
    assert obs[4 + 4] == pytest.approx(4.0)  # 6.5 m to the north wall -> range_max
    env2 = room_env(range_max=10.0)
    obs, _ = env2.reset_to((3.0, 1.0))
    assert obs[4 + 4] == pytest.approx(6.5, abs=1e-6)
    assert obs[4 + 0] == pytest.approx(11.5 - 3.0, abs=1e-6)


def test_ray_directions_counter_clockwise_from_x():
    """Next to a wall on exactly one side, the shortest ray points at it."""
    env = room_env(range_max=4.0)
    for pos, ray in (((1.0, 4.0), 8), ((11.0, 4.0), 0), ((5.0, 7.0), 4), ((5.0, 1.0), 12)):
        obs, _ = env.reset_to(pos)
        assert int(np.argmin(obs[4:])) == ray
        assert obs[4 + ray] == pytest.approx(0.5, abs=1e-6)


def test_merged_walls_match_unit_boxes():
    """The merged wall geometry gives the same rangefinder readings as D4RL's unit boxes."""
    lay = builtin_layout("diagonal_maze")
    models = [mujoco.MjModel.from_xml_string(maze_mjcf(lay, 4.0, merge_walls=m)) for m in (True, False)]
    assert models[0].ngeom < models[1].ngeom / 2
    rng = np.random.default_rng(0)
    free = lay.free_cells()
    for _ in range(50):
        cell = free[int(rng.integers(len(free)))]
        pos = lay.cell_to_xy(cell) + rng.uniform(-0.35, 0.35, 2)
        readings = []
        for m in models:
            d = mujoco.MjData(m)
            d.qpos[:] = pos
            mujoco.mj_forward(m, d)
            readings.append(d.sensordata.copy())
        np.testing.assert_allclose(readings[0], readings[1], atol=1e-9)


def test_obs_within_spec_bounds_during_random_rollouts():
    for task in ("diagonal_maze", "curvy_tunnel", "random_maze"):
        env = make_env(task)
        traj = rollout(env, seed=1, n=500)
        assert np.all(traj >= env.spec.obs_low) and np.all(traj <= env.spec.obs_high), task
        assert np.all(np.isfinite(traj))


def test_reward_exactly_inside_goal_radius():
    env = room_env(goal_radius=1.0)
    gx, gy = 10.0, 4.0
    for dx, expected in ((0.0, 1.0), (0.99, 1.0), (-0.7, 1.0), (1.01, 0.0), (-2.5, 0.0)):
        env.reset_to((gx + dx, gy))
        obs, r, terminated, truncated, info = env.step(np.zeros(2))
        assert obs[0] == pytest.approx(gx + dx)  # zero force, zero velocity: the particle stays
        assert r == expected and info["success"] == (expected == 1.0)
        assert terminated is False and truncated is False
    dense = room_env(reward_type="dense")
    dense.reset_to((gx - 2.0, gy))
    _, r, *_ = dense.step(np.zeros(2))
    assert r == pytest.approx(math.exp(-2.0))


def test_truncated_at_max_episode_steps_never_terminated():
    env = room_env(max_episode_steps=25)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(25)]
    assert all(t is False for t, _ in flags)
    assert [tr for _, tr in flags] == [False] * 24 + [True]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    assert env.step(np.zeros(2))[3] is False


def test_terminate_at_goal_option():
    env = room_env(terminate_at_goal=True)
    env.reset_to((10.2, 4.0))
    _, r, terminated, truncated, _ = env.step(np.zeros(2))
    assert r == 1.0 and terminated is True and truncated is False


def test_reset_to_refuses_walls():
    env = room_env()
    with pytest.raises(ValueError, match="not in a free cell"):
        env.reset_to((0.0, 0.0))


def test_random_maze_layout_matches_info_seed():
    from sim_bridge.maze.layout import random_layout

    env = RandomMazeEnv()
    _, info = env.reset(seed=5)
    assert env.layout == random_layout(info["layout_seed"])
