"""Plot command: PNG written for a layout with trajectories; bad trajectory shapes are refused."""
import numpy as np
import pytest

from sim_bridge.maze.layout import builtin_layout
from sim_bridge.maze.plot import main, plot_layout


def test_plot_layout_writes_png(tmp_path):
    lay = builtin_layout("curvy_tunnel")
    xy = np.linspace(lay.cell_to_xy(lay.start), lay.cell_to_xy(lay.goal), 50)
    out = plot_layout(lay, [xy, xy + 0.2], ["a", "b"], tmp_path / "p.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(ValueError, match="labels"):
        plot_layout(lay, [xy], ["a", "b"], tmp_path / "q.png")
    with pytest.raises(ValueError, match=r"\(T, 2\)"):
        plot_layout(lay, [np.zeros(5)], ["a"], tmp_path / "q.png")
    with pytest.raises(ValueError, match="colours"):
        plot_layout(lay, [xy], ["a"], tmp_path / "q.png", colours=["red", "blue"])


def test_plot_layout_draws_each_trajectory_in_its_given_colour(tmp_path):
    import matplotlib.image

    lay = builtin_layout("curvy_tunnel")
    xy = np.linspace(lay.cell_to_xy(lay.start), lay.cell_to_xy(lay.goal), 50)

    def has(path, rgb):  # some pixel within a small distance of the colour
        img = matplotlib.image.imread(path)[..., :3]
        return bool((np.abs(img - np.array(rgb)).max(axis=-1) < 0.05).any())
    out = plot_layout(lay, [xy], ["a"], tmp_path / "m.png", colours=["#ff00ff"])
    assert has(out, (1.0, 0.0, 1.0))
    assert not has(plot_layout(lay, [xy], ["a"], tmp_path / "d.png"), (1.0, 0.0, 1.0))  # default cycle


def test_plot_cli_from_npz_and_planner(tmp_path):
    npz = tmp_path / "roll.npz"
    np.savez(npz, run0=np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 2.5]]))
    out = tmp_path / "cli.png"
    assert main(["diagonal_maze", "--npz", str(npz), "--planner", "--out", str(out)]) == 0
    assert out.stat().st_size > 5000
