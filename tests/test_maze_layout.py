"""Layout text format: shipped layouts parse, malformed files are refused at the right line/column,
the random generator is seeded and always yields enclosed mazes with a reachable goal."""
import numpy as np
import pytest

from sim_bridge.maze.layout import (LayoutError, RandomMazeConfig, builtin_layout, builtin_layout_names,
                                    grid_distances, load_layout, parse_layout, random_layout, shortest_path,
                                    shortest_path_length)

GOOD = """; a comment
#######
#S..#.#
#.#...#
#...#G#
#######
"""


def test_shipped_layouts_parse_with_documented_sizes_and_path_lengths():
    assert {"diagonal_maze", "curvy_tunnel"} <= set(builtin_layout_names())
    diag = builtin_layout("diagonal_maze")
    tunnel = builtin_layout("curvy_tunnel")
    assert (diag.n_rows, diag.n_cols) == (23, 23)
    assert (tunnel.n_rows, tunnel.n_cols) == (18, 17)
    # the numbers written in the layout files' comments and in docs/LAYOUTS.md
    assert shortest_path_length(diag) == 42
    assert shortest_path_length(tunnel) == 43
    # start in the south-west corner, goal in the centre of the diagonal maze
    assert diag.start == (21, 1) and diag.goal == (11, 11)


def test_diagonal_maze_corridors_are_two_cell_staircases():
    """Right-angle motion must zigzag: on the shortest grid path almost every move turns (straight runs of
    one cell), only where a gate crosses a ring a few cells line up."""
    diag = builtin_layout("diagonal_maze")
    path = shortest_path(diag.walls, diag.start, diag.goal)
    moves = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:])]
    runs, n = [], 1
    for m0, m1 in zip(moves, moves[1:]):
        if m0 == m1:
            n += 1
        else:
            runs.append(n)
            n = 1
    runs.append(n)
    assert sum(r == 1 for r in runs) >= 0.7 * len(runs)
    assert len(runs) >= 0.7 * len(moves)  # 42 moves, 32 straight runs
    assert max(runs) <= 5


def test_round_trip_text():
    lay = parse_layout(GOOD, name="good")
    assert (lay.n_rows, lay.n_cols, lay.start, lay.goal) == (5, 7, (1, 1), (3, 5))
    assert parse_layout(lay.to_text(("again",))) == lay
    assert shortest_path_length(lay) == 6


def test_geometry_convention():
    lay = parse_layout(GOOD)
    # row 0 is the top line: the start (row 1, col 1) of a 5-row maze is at y = 3
    np.testing.assert_array_equal(lay.cell_to_xy((1, 1)), [1.0, 3.0])
    assert lay.xy_to_cell((1.3, 2.8)) == (1, 1)
    assert lay.xy_to_cell(lay.cell_to_xy((3, 5))) == (3, 5)


@pytest.mark.parametrize("text, line, column, words", [
    ("#####\n#S.x#\n#..G#\n#####\n", 2, 4, "unknown character 'x'"),
    ("; c\n#####\n#S..#\n#.G#\n#####\n", 4, 5, "ragged row"),
    ("#####\n#S..#\n#.G.##\n#####\n", 3, 6, "ragged row"),
    ("#####\n#...#\n#..G#\n#####\n", None, None, "no start"),
    ("#####\n#S..#\n#...#\n#####\n", None, None, "no goal"),
    ("#####\n#S.S#\n#..G#\n#####\n", 2, 4, "second start"),
    ("#####\n#SG.#\n#..G#\n#####\n", 3, 4, "second goal"),
    ("#####\n#S...\n#..G#\n#####\n", 2, 5, "not enclosed"),
    ("##.##\n#S..#\n#..G#\n#####\n", 1, 3, "not enclosed"),
    ("#####\n#S#.#\n###G#\n#####\n", 3, 4, "not reachable"),
    ("#####\n#S..#\n\n#..G#\n#####\n", 3, 1, "blank line inside"),
])
def test_malformed_layouts_are_refused_with_line_and_column(text, line, column, words):
    with pytest.raises(LayoutError) as ei:
        parse_layout(text, source="bad.txt")
    err = ei.value
    assert words in str(err)
    assert (err.line, err.column) == (line, column)
    if line is not None:
        assert f"bad.txt:{line}:{column}:" in str(err)


def test_load_layout_names_file_in_errors(tmp_path):
    p = tmp_path / "broken.txt"
    p.write_text("#####\n#S.?#\n#..G#\n#####\n")
    with pytest.raises(LayoutError, match=r"broken\.txt:2:4: unknown character"):
        load_layout(p)


def test_random_layout_is_seeded():
    a, b, c = random_layout(7), random_layout(7), random_layout(8)
    assert a == b
    assert a != c


@pytest.mark.parametrize("seed", range(0, 2000, 5))
def test_random_layouts_are_valid_mazes(seed):
    cfg = RandomMazeConfig()
    lay = random_layout(seed, cfg)
    assert cfg.min_size <= lay.n_rows <= cfg.max_size and cfg.min_size <= lay.n_cols <= cfg.max_size
    # the generated maze passes the strict parser (enclosed, one S and one G, goal reachable)
    again = parse_layout(lay.to_text())
    assert again == lay
    dist = grid_distances(lay.walls, lay.start)
    assert dist[lay.goal] >= cfg.min_start_goal_dist
    # every free cell is connected (one component)
    assert np.all(dist[~lay.walls] >= 0)


def test_random_layouts_vary_and_have_loops():
    """Across seeds: different sizes, and some mazes have cycles (free cells > tree edges + 1)."""
    sizes, loops = set(), 0
    for seed in range(40):
        lay = random_layout(seed)
        sizes.add((lay.n_rows, lay.n_cols))
        free = ~lay.walls
        edges = int(np.sum(free[1:, :] & free[:-1, :]) + np.sum(free[:, 1:] & free[:, :-1]))
        loops += edges > free.sum() - 1
    assert len(sizes) >= 10
    assert loops >= 20
