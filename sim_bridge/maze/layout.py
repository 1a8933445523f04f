"""Maze layouts: a plain-text grid format, its strict parser, grid distances and a seeded maze generator.

Text format (one character per cell, one line per grid row, the first grid line is the top of the maze)::

    ; comment lines start with ';' and may appear anywhere (also blank lines before/after the grid)
    #######
    #S..#.#
    #.#...#
    #...#G#
    #######

- ``#`` wall, ``.`` free, ``S`` start (free), ``G`` goal (free); exactly one ``S`` and one ``G``.
- Every row has the same length (trailing whitespace is ignored), the outermost rows and columns are
  walls (the maze is enclosed), and the goal is reachable from the start through 4-connected free cells.
- Blank lines are allowed before and after the grid, not inside it.

The parser refuses anything else with a :class:`LayoutError` naming the file, the line and the column
(both 1-based, counted in the file including comment lines).

Geometry (used by the MJCF builder, the env, the planner and the plots): one cell is 1 m; the centre of
the cell in grid row ``r`` (0 = top line) and column ``c`` (0 = left) is at world ``x = c``,
``y = n_rows - 1 - r``, so a plot of the world with y up looks like the text file.
"""
from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

WALL, FREE, START, GOAL = "#", ".", "S", "G"
COMMENT = ";"
_ALPHABET = {WALL, FREE, START, GOAL}

Cell = tuple[int, int]  # (row, col), row 0 = top line of the layout file


class LayoutError(ValueError):
    """A layout text is malformed; ``line``/``column`` (1-based) point at the fault when known."""

    def __init__(self, message: str, source: str = "<layout>", line: int | None = None,
                 column: int | None = None) -> None:
        self.source, self.line, self.column = source, line, column
        where = source
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True, eq=False)
class Layout:
    """A parsed maze: wall grid (True = wall), start and goal cells."""

    name: str
    walls: np.ndarray  # bool (n_rows, n_cols)
    start: Cell
    goal: Cell
    source: str = field(default="<layout>")

    def __post_init__(self) -> None:
        w = np.array(self.walls, dtype=bool)
        w.setflags(write=False)
        object.__setattr__(self, "walls", w)

    @property
    def n_rows(self) -> int:
        return int(self.walls.shape[0])

    @property
    def n_cols(self) -> int:
        return int(self.walls.shape[1])

    def is_free(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.n_rows and 0 <= c < self.n_cols and not self.walls[r, c]

    def free_cells(self) -> list[Cell]:
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(~self.walls))]

    def cell_to_xy(self, cell: Cell) -> np.ndarray:
        """World position (metres) of a cell centre."""
        r, c = cell
        return np.array([float(c), float(self.n_rows - 1 - r)])

    def xy_to_cell(self, xy) -> Cell:
        """Cell containing a world position (nearest cell centre)."""
        x, y = float(xy[0]), float(xy[1])
        return (int(round(self.n_rows - 1 - y)), int(round(x)))

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space (low, high) corners of the whole grid, walls included."""
        return np.array([-0.5, -0.5]), np.array([self.n_cols - 0.5, self.n_rows - 0.5])

    def to_text(self, comments: tuple[str, ...] = ()) -> str:
        """The layout in the text format (parse_layout(to_text()) gives back an equal layout)."""
        rows = []
        for r in range(self.n_rows):
            chars = [WALL if self.walls[r, c] else FREE for c in range(self.n_cols)]
            if r == self.start[0]:
                chars[self.start[1]] = START
            if r == self.goal[0]:
                chars[self.goal[1]] = GOAL
            rows.append("".join(chars))
        head = [f"{COMMENT} {c}" for c in comments]
        return "\n".join(head + rows) + "\n"

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Layout) and self.start == other.start and self.goal == other.goal
                and np.array_equal(self.walls, other.walls))

    def __hash__(self) -> int:
        return hash((self.walls.tobytes(), self.walls.shape, self.start, self.goal))


# ----------------------------------------------------------------------------------------------------
# Grid search
# ----------------------------------------------------------------------------------------------------
NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1))  # up, down, left, right (4-connected)


def grid_distances(walls: np.ndarray, source: Cell) -> np.ndarray:
    """BFS step counts from ``source`` to every cell over 4-connected free cells (-1 = unreachable)."""
    n_rows, n_cols = walls.shape
    dist = np.full((n_rows, n_cols), -1, dtype=np.int64)
    if walls[source]:
        return dist
    dist[source] = 0
    queue = deque([source])
    while queue:
        r, c = queue.popleft()
        d = dist[r, c] + 1
        for dr, dc in NEIGHBOURS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < n_rows and 0 <= cc < n_cols and not walls[rr, cc] and dist[rr, cc] < 0:
                dist[rr, cc] = d
                queue.append((rr, cc))
    return dist


def shortest_path(walls: np.ndarray, start: Cell, goal: Cell) -> list[Cell]:
    """Cells of one shortest 4-connected path from start to goal, both included ([] if unreachable).

    Ties are broken deterministically (neighbour order up, down, left, right when walking back from the
    goal along decreasing distance-to-start).
    """
    dist = grid_distances(walls, start)
    if dist[goal] < 0:
        return []
    path = [goal]
    r, c = goal
    while (r, c) != start:
        for dr, dc in NEIGHBOURS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < walls.shape[0] and 0 <= cc < walls.shape[1] and dist[rr, cc] == dist[r, c] - 1:
                r, c = rr, cc
                break
        path.append((r, c))
    return path[::-1]


def shortest_path_length(layout: Layout) -> int:
    """Number of moves (cell-to-cell steps) on a shortest grid path from start to goal."""
    return int(grid_distances(layout.walls, layout.start)[layout.goal])


# ----------------------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------------------
def parse_layout(text: str, name: str = "layout", source: str = "<layout>") -> Layout:
    """Parse the text format (see module docstring); raise LayoutError with line and column on faults."""
    lines = text.splitlines()
    grid_rows: list[tuple[int, str]] = []  # (1-based file line number, row text)
    blank_after_grid: int | None = None
    for i, raw in enumerate(lines, start=1):
        if raw.startswith(COMMENT):
            continue
        row = raw.rstrip()
        if not row:
            if grid_rows and blank_after_grid is None:
                blank_after_grid = i
            continue
        if blank_after_grid is not None:
            raise LayoutError("blank line inside the grid", source, blank_after_grid, 1)
        grid_rows.append((i, row))
    if not grid_rows:
        raise LayoutError("no grid rows (only comments or blank lines)", source)

    width = len(grid_rows[0][1])
    starts: list[tuple[int, int, Cell]] = []
    goals: list[tuple[int, int, Cell]] = []
    walls = np.zeros((len(grid_rows), width), dtype=bool)
    for r, (line_no, row) in enumerate(grid_rows):
        for c, ch in enumerate(row):
            if ch not in _ALPHABET:
                raise LayoutError(f"unknown character {ch!r} (allowed: '#' wall, '.' free, 'S' start, "
                                  f"'G' goal, ';' comment line)", source, line_no, c + 1)
            if c >= width:
                break
            walls[r, c] = ch == WALL
            if ch == START:
                starts.append((line_no, c + 1, (r, c)))
            elif ch == GOAL:
                goals.append((line_no, c + 1, (r, c)))
        if len(row) != width:
            col = min(len(row), width) + 1
            raise LayoutError(f"ragged row: {len(row)} cells, the first grid row has {width}",
                              source, line_no, col)
    for label, found in (("start 'S'", starts), ("goal 'G'", goals)):
        if not found:
            raise LayoutError(f"no {label} cell", source)
        if len(found) > 1:
            line_no, col, _ = found[1]
            raise LayoutError(f"second {label} cell (the first is at line {found[0][0]}, column "
                              f"{found[0][1]}); exactly one is allowed", source, line_no, col)
    n_rows = len(grid_rows)
    for r, (line_no, row) in enumerate(grid_rows):
        for c in range(width):
            on_border = r in (0, n_rows - 1) or c in (0, width - 1)
            if on_border and row[c] != WALL:
                raise LayoutError(f"not enclosed by walls: border cell is {row[c]!r}, must be '#'",
                                  source, line_no, c + 1)
    (_, _, start), (g_line, g_col, goal) = starts[0], goals[0]
    if grid_distances(walls, start)[goal] < 0:
        raise LayoutError("goal 'G' is not reachable from start 'S' through free cells",
                          source, g_line, g_col)
    return Layout(name=name, walls=walls, start=start, goal=goal, source=source)


def load_layout(path: str | os.PathLike, name: str | None = None) -> Layout:
    """Read and parse a layout file; the name defaults to the file stem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise LayoutError(f"not a UTF-8 text file ({e})", str(path)) from e
    return parse_layout(text, name=name or path.stem, source=str(path))


LAYOUT_DIR = Path(__file__).resolve().parent / "layouts"


def builtin_layout_names() -> list[str]:
    """Names of the layouts shipped in sim_bridge/maze/layouts/."""
    return sorted(p.stem for p in LAYOUT_DIR.glob("*.txt"))


def builtin_layout(name: str) -> Layout:
    path = LAYOUT_DIR / f"{name}.txt"
    if not path.is_file():
        raise KeyError(f"no built-in layout {name!r} (known: {builtin_layout_names()})")
    return load_layout(path, name=name)


# ----------------------------------------------------------------------------------------------------
# Random mazes for demonstrations
# ----------------------------------------------------------------------------------------------------
# Bump when random_layout(seed, cfg) yields different layouts for the same seed and cfg (stored in the
# dataset metadata, so a dataset's layout seeds can be checked against the code that rebuilds them).
GENERATOR_VERSION = 2


@dataclass(frozen=True)
class RandomMazeConfig:
    """Parameters of the random maze generator (all sizes include the enclosing walls)."""

    min_size: int = 7
    max_size: int = 12
    loop_prob: float = 0.15   # probability to open each remaining wall between two corridor cells
    open_prob: float = 0.08   # probability to clear any other interior wall cell (rooms, wide spots)
    min_start_goal_dist: int = 5  # grid moves between start and goal (lowered if the maze is too small)

    def __post_init__(self) -> None:
        if not 5 <= self.min_size <= self.max_size:
            raise ValueError(f"RandomMazeConfig: need 5 <= min_size <= max_size, got "
                             f"{self.min_size}, {self.max_size}")
        for n in ("loop_prob", "open_prob"):
            if not 0.0 <= getattr(self, n) <= 1.0:
                raise ValueError(f"RandomMazeConfig.{n} must be in [0, 1]")
        if self.min_start_goal_dist < 1:
            raise ValueError("RandomMazeConfig.min_start_goal_dist must be >= 1")


def random_layout(seed: int, cfg: RandomMazeConfig = RandomMazeConfig()) -> Layout:
    """A random enclosed maze, reproducible from ``seed``: corridors with some loops and open spots.

    1. Size: rows and columns drawn independently from [min_size, max_size].
    2. Corridors: a depth-first-search (recursive backtracker) spanning tree on the lattice of odd
       (row, col) cells; for even sizes the extra last interior row/column is opened next to free cells
       of its neighbour row/column with probability 1/2.
    3. Loops: each wall cell between two free lattice neighbours is opened with ``loop_prob``.
    4. Open spots: each other interior wall cell is cleared with ``open_prob``; cleared cells that do not
       connect to the corridors are filled again, so all free cells form one component.
    5. Start and goal: distinct random free cells at least ``min_start_goal_dist`` moves apart (after 20
       unlucky starts, the goal farthest from the last one).
    """
    rng = np.random.default_rng(seed)
    n_rows = int(rng.integers(cfg.min_size, cfg.max_size + 1))
    n_cols = int(rng.integers(cfg.min_size, cfg.max_size + 1))
    walls = np.ones((n_rows, n_cols), dtype=bool)
    lat_r = list(range(1, n_rows - 1, 2))
    lat_c = list(range(1, n_cols - 1, 2))

    # 2. spanning tree by iterative DFS
    visited = np.zeros((len(lat_r), len(lat_c)), dtype=bool)
    i0, j0 = int(rng.integers(len(lat_r))), int(rng.integers(len(lat_c)))
    stack = [(i0, j0)]
    visited[i0, j0] = True
    walls[lat_r[i0], lat_c[j0]] = False
    while stack:
        i, j = stack[-1]
        options = [(i + di, j + dj) for di, dj in NEIGHBOURS
                   if 0 <= i + di < len(lat_r) and 0 <= j + dj < len(lat_c) and not visited[i + di, j + dj]]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        visited[ni, nj] = True
        walls[lat_r[ni], lat_c[nj]] = False
        walls[(lat_r[i] + lat_r[ni]) // 2, (lat_c[j] + lat_c[nj]) // 2] = False
        stack.append((ni, nj))
    # even sizes: one extra interior row / column next to the last lattice row / column
    if n_rows % 2 == 0:
        r = n_rows - 2
        for c in range(1, n_cols - 1):
            if not walls[r - 1, c] and rng.random() < 0.5:
                walls[r, c] = False
    if n_cols % 2 == 0:
        c = n_cols - 2
        for r in range(1, n_rows - 1):
            if not walls[r, c - 1] and rng.random() < 0.5:
                walls[r, c] = False

    # 3. loops and 4. open spots (removing a wall can only add connections)
    for r in range(1, n_rows - 1):
        for c in range(1, n_cols - 1):
            if not walls[r, c]:
                continue
            vertical = not walls[r - 1, c] and not walls[r + 1, c]
            between = vertical or (not walls[r, c - 1] and not walls[r, c + 1])
            if rng.random() < (cfg.loop_prob if between else cfg.open_prob):
                walls[r, c] = False

    # cleared cells not touching the corridors would form separate pockets: fill them again
    walls[grid_distances(walls, (lat_r[i0], lat_c[j0])) < 0] = True

    # 5. start and goal
    free = [(int(r), int(c)) for r, c in zip(*np.nonzero(~walls))]
    for _ in range(20):  # a start with a goal far enough away (a few starts in tiny mazes have none)
        start = free[int(rng.integers(len(free)))]
        dist = grid_distances(walls, start)
        far = [cell for cell in free if dist[cell] >= cfg.min_start_goal_dist]
        if far:
            break
    else:
        far = [cell for cell in free if dist[cell] == dist.max()]
    goal = far[int(rng.integers(len(far)))]
    return Layout(name=f"random_{seed}", walls=walls, start=start, goal=goal, source=f"random_layout({seed})")
