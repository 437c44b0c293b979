"""One description of a world, shared by the grid and the MuJoCo point-mass maze.

A :class:`MazeSpec` is a wall grid plus start cells and default training goals. It reads the
text format (``#`` wall, ``.`` free, ``S`` start, ``G`` goal), strings, files and
gymnasium-robotics ``maze_map`` lists, and answers the graph questions every learner and
evaluation needs: free cells, neighbours, BFS shortest-path distances, cell <-> (x, y).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

Cell = tuple[int, int]

# Action order of every grid world here: up, down, left, right as (d_row, d_col).
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
WALL, FREE, START, GOAL = "#", ".", "S", "G"


class MazeError(ValueError):
    """Bad maze or goal input; the message is one line naming the problem and the fix."""


@dataclass(frozen=True, eq=False)
class MazeSpec:
    """Walls (True = wall) plus start cells and default training goals, all as (row, col)."""

    walls: np.ndarray
    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...] = ()
    name: str = "maze"
    scale: float = field(default=1.0)
    source: str = ""  # the file it was read from ('' for a built-in or a text), for messages

    def __post_init__(self) -> None:
        walls = np.asarray(self.walls, dtype=bool)
        walls.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        if walls.ndim != 2 or walls.size == 0:
            raise MazeError(f"maze {self.name!r}: walls must be a non-empty 2-D grid")
        if walls.all():
            raise MazeError(f"maze {self.name!r} has no free cell: mark at least one cell '.'")
        object.__setattr__(self, "starts", tuple(self.check_cell(c, "start") for c in self.starts))
        object.__setattr__(self, "goals", tuple(self.check_cell(c, "goal") for c in self.goals))
        if not self.starts:
            # No 'S': start from the first free cell in reading order, so every maze is usable.
            object.__setattr__(self, "starts", (self.free_cells[0],))
        for i, goal in enumerate(self.goals):
            if goal in self.goals[:i]:
                raise MazeError(f"training goal {goal} is listed twice; give each goal once")
            if goal in self.starts:
                raise MazeError(f"training goal {goal} is a start cell; choose another free cell")
            self.check_reachable(goal)

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_text(cls, text: str, name: str = "maze") -> MazeSpec:
        """Parse the text format; blank leading/trailing lines and trailing spaces are ignored."""
        rows = [line.rstrip() for line in text.strip("\n").splitlines()]
        if any(not r.strip() for r in rows):
            blank = next(i for i, r in enumerate(rows) if not r.strip())
            raise MazeError(f"maze {name!r} has a blank line at row {blank}; remove it")
        if not rows:
            raise MazeError(f"maze {name!r} is empty: give one row per line of '#', '.', 'S', 'G'")
        for r, line in enumerate(rows):  # before the widths: a tab makes a row look ragged
            c = next((c for c, ch in enumerate(line) if ch not in (WALL, FREE, START, GOAL)), None)
            if c is not None:
                raise MazeError(
                    f"maze {name!r} has unknown character {line[c]!r} at row {r}, column {c}; "
                    "use '#' wall, '.' free, 'S' start, 'G' goal"
                )
        widths = {len(r) for r in rows}
        if len(widths) > 1:
            bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
            raise MazeError(
                f"maze {name!r} has ragged rows: row {bad} has {len(rows[bad])} characters, "
                f"row 0 has {len(rows[0])}; make every row the same width"
            )
        walls = np.zeros((len(rows), len(rows[0])), dtype=bool)
        starts: list[Cell] = []
        goals: list[Cell] = []
        for r, line in enumerate(rows):
            for c, ch in enumerate(line):
                if ch == WALL:
                    walls[r, c] = True
                elif ch == START:
                    starts.append((r, c))
                elif ch == GOAL:
                    goals.append((r, c))
        return cls(walls, tuple(starts), tuple(goals), name=name)

    @classmethod
    def from_file(cls, path: str | Path) -> MazeSpec:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8-sig")  # a BOM is not part of the maze
        except OSError as exc:
            raise MazeError(f"cannot read maze file {str(path)!r}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise MazeError(f"maze file {str(path)!r} is not text; write it with # . S G") from None
        return replace(cls.from_text(text, name=path.stem), source=str(path))

    @classmethod
    def from_maze_map(cls, maze_map: list[list], name: str = "maze") -> MazeSpec:
        """Read a gymnasium-robotics ``maze_map``: 1 wall, 0 free, "r" reset, "g" goal, "c" both."""
        if not maze_map or len({len(row) for row in maze_map}) != 1:
            raise MazeError(f"maze_map {name!r} must be a non-empty list of equal-length rows")
        walls = np.zeros((len(maze_map), len(maze_map[0])), dtype=bool)
        starts: list[Cell] = []
        goals: list[Cell] = []
        for r, row in enumerate(maze_map):
            for c, v in enumerate(row):
                if v == 1:
                    walls[r, c] = True
                elif v in ("r", "c", "C"):
                    starts.append((r, c))
                if v in ("g", "c", "C"):
                    goals.append((r, c))
                elif v not in (0, 1, "r"):
                    raise MazeError(f"maze_map {name!r}: unknown value {v!r} at ({r}, {c})")
        return cls(walls, tuple(starts), tuple(goals), name=name)

    def to_maze_map(self) -> list[list]:
        """gymnasium-robotics ``maze_map`` with this spec's start ("r") and goal ("g") cells."""
        grid: list[list] = [[1 if w else 0 for w in row] for row in self.walls.tolist()]
        for r, c in self.starts:
            grid[r][c] = "r"
        for r, c in self.goals:
            grid[r][c] = "c" if grid[r][c] == "r" else "g"
        return grid

    def to_text(self) -> str:
        chars = np.where(self.walls, WALL, FREE).astype("<U1")
        for r, c in self.starts:
            chars[r, c] = START
        for r, c in self.goals:
            chars[r, c] = GOAL
        return "\n".join("".join(row) for row in chars)

    def with_goals(self, goals: list[Cell] | tuple[Cell, ...]) -> MazeSpec:
        """The same world with other training goals (validated: free, reachable)."""
        return replace(self, goals=tuple(tuple(g) for g in goals))

    # ----------------------------------------------------------------- geometry
    @property
    def shape(self) -> Cell:
        return self.walls.shape  # type: ignore[return-value]

    @cached_property
    def free_cells(self) -> list[Cell]:
        """Free cells in reading order; a cell's position here is its state index."""
        return [(int(r), int(c)) for r, c in np.argwhere(~self.walls)]

    @cached_property
    def index_grid(self) -> np.ndarray:
        """(H, W) array: state index of each free cell, -1 on walls."""
        grid = np.full(self.shape, -1, dtype=np.int64)
        for i, (r, c) in enumerate(self.free_cells):
            grid[r, c] = i
        grid.setflags(write=False)
        return grid

    @property
    def n_states(self) -> int:
        return len(self.free_cells)

    def index(self, cell: Cell) -> int:
        return int(self.index_grid[cell])

    def is_free(self, cell: Cell) -> bool:
        r, c = cell
        h, w = self.shape
        return 0 <= r < h and 0 <= c < w and not self.walls[r, c]

    def check_cell(self, cell, what: str = "cell") -> Cell:
        """Return ``cell`` as (row, col) or raise a one-line MazeError saying why it is unusable."""
        try:
            r, c = (int(v) for v in np.asarray(cell).reshape(-1))
        except (TypeError, ValueError):
            raise MazeError(f"{what} {cell!r} is not a (row, col) pair; write it as R,C") from None
        h, w = self.shape
        if not (0 <= r < h and 0 <= c < w):
            raise MazeError(
                f"{what} ({r}, {c}) is outside maze {self.name!r} of {h} rows x {w} columns; "
                f"pick 0 <= row < {h}, 0 <= col < {w}"
            )
        if self.walls[r, c]:
            raise MazeError(
                f"{what} ({r}, {c}) is inside a wall of maze {self.name!r}; "
                f"pick a free cell (see `ihrl mazes {self.source or self.name}`)"
            )
        return (r, c)

    def check_reachable(self, goal: Cell) -> None:
        if not self.reachable_from_starts[self.index(goal)]:
            raise MazeError(
                f"goal {goal} cannot be reached from any start cell of maze {self.name!r}; "
                "pick a goal in the start's connected region"
            )

    @cached_property
    def reachable_from_starts(self) -> np.ndarray:
        """(n_states,) mask of the states some start reaches: one BFS, not the all-pairs
        table (which a goal check on a large maze should not pay for)."""
        seen = np.zeros(self.n_states, dtype=bool)
        frontier = [self.index(s) for s in self.starts]
        seen[frontier] = True
        while frontier:
            nxt = np.unique(self.transitions[frontier])
            frontier = nxt[~seen[nxt]].tolist()
            seen[frontier] = True
        return seen

    @cached_property
    def transitions(self) -> np.ndarray:
        """(n_states, 4) next-state table; bumping into a wall or the border stays put."""
        nxt = np.empty((self.n_states, len(MOVES)), dtype=np.int64)
        for i, (r, c) in enumerate(self.free_cells):
            for a, (dr, dc) in enumerate(MOVES):
                cell = (r + dr, c + dc)
                nxt[i, a] = self.index(cell) if self.is_free(cell) else i
        nxt.setflags(write=False)
        return nxt

    def neighbours(self, cell: Cell) -> list[Cell]:
        r, c = cell
        return [(r + dr, c + dc) for dr, dc in MOVES if self.is_free((r + dr, c + dc))]

    @property
    def longest_path(self) -> int:
        """D, the longest shortest path in moves (at least 1): the defaults that follow the
        maze (time limit, discount, the grid's posterior weight) are read off it."""
        return max(1, int(self.distances.max()))

    def default_time_limit(self) -> int:
        """Generous but finite: four times the longest shortest path, at least 50 steps."""
        return max(50, 4 * self.longest_path)

    def default_discount(self) -> float:
        """``max(0.95, 1 - 1/D)`` for the longest shortest path D: the farthest cell keeps
        about a third (1/e) of a reached goal's value, as at 0.95 on the 20-move four rooms.
        At 0.95 a goal 84 moves away is worth 0.013, less than one step's posterior charge,
        and the workers of a 21x21 labyrinth stopped short of it."""
        return max(0.95, 1.0 - 1.0 / self.longest_path)

    @cached_property
    def distances(self) -> np.ndarray:
        """(n_states, n_states) BFS shortest-path lengths in moves; -1 where unreachable."""
        from scipy.sparse import csr_matrix  # here, not at the top: `ihrl mazes` stays light
        from scipy.sparse.csgraph import shortest_path

        n = self.n_states
        src = np.repeat(np.arange(n), len(MOVES))
        dst = self.transitions.reshape(-1)
        graph = csr_matrix((np.ones(src.size), (src, dst)), shape=(n, n))
        hops = shortest_path(graph, method="D", directed=True, unweighted=True)
        dist = np.where(np.isinf(hops), -1, hops).astype(np.int64)
        dist.setflags(write=False)
        return dist

    def distance(self, a: Cell, b: Cell) -> int:
        """Shortest path length between two free cells in moves (-1 if unreachable)."""
        return int(self.distances[self.index(a), self.index(b)])

    def cell_to_xy(self, cell) -> np.ndarray:
        """Cell centre in gymnasium-robotics maze coordinates (x right, y up, origin at centre)."""
        rc = np.asarray(cell, dtype=float)
        h, w = self.shape
        x = (rc[..., 1] + 0.5) * self.scale - w * self.scale / 2
        y = h * self.scale / 2 - (rc[..., 0] + 0.5) * self.scale
        return np.stack([x, y], axis=-1)

    def xy_to_cell(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        h, w = self.shape
        col = np.floor((xy[..., 0] + w * self.scale / 2) / self.scale)
        row = np.floor((h * self.scale / 2 - xy[..., 1]) / self.scale)
        return np.stack([row, col], axis=-1).astype(np.int64)


# --------------------------------------------------------------------- built-in layouts
BUILTIN_DIR = Path(__file__).with_name("mazes")
DEFAULT_MAZE = "open"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.txt"))


def user_maze_file(maze: str) -> Path | None:
    """The maze file ``maze`` names, where it names one that is no built-in layout (as
    :func:`load_maze` reads it): None for a built-in name, a maze text or no file."""
    if "\n" in maze or (BUILTIN_DIR / f"{maze}.txt").is_file() or not Path(maze).is_file():
        return None
    return Path(maze)


def load_maze(maze: str | Path | MazeSpec | list) -> MazeSpec:
    """A built-in name, a maze file path, a maze text, a ``maze_map`` list or a spec."""
    if isinstance(maze, MazeSpec):
        return maze
    if isinstance(maze, list):
        return MazeSpec.from_maze_map(maze)
    text = str(maze)
    if "\n" in text:
        return MazeSpec.from_text(text)
    if (BUILTIN_DIR / f"{text}.txt").is_file():
        return MazeSpec.from_file(BUILTIN_DIR / f"{text}.txt")
    if (path := user_maze_file(text)) is not None:
        return MazeSpec.from_file(path)
    raise MazeError(
        f"unknown maze {text!r}: not a built-in layout ({', '.join(builtin_names())}) "
        "nor an existing file"
    )
