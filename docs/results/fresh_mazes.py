"""Draw the mazes of the fresh-maze grid study (``generalize_fresh_mazes.sh``), as a new user
might bring them: none was looked at before its study ran, and nothing was tuned on them.

    python docs/results/fresh_mazes.py OUT_DIR

Writes nine maze files: five 25x25 perfect mazes (randomised Prim: many short dead ends,
unlike the depth-first maze's long corridors), a 23x23 Prim maze with walls knocked out
(loops), an 11x33 one with fewer, a 15x27 maze of 2 x 4 rooms and a 25x25 one of 4 x 4 rooms,
each room joined to its right and lower neighbours by one door at a random place. The start
and the training goals (8, or 4 on the braided and the 4 x 4 rooms) are free cells drawn at
random, the goals at least 3 moves from the start. Every draw is seeded: the same files come
out every time.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from envs.maze import MazeSpec

STEPS = ((0, 1), (1, 0), (0, -1), (-1, 0))


def prim(rows: int, cols: int, seed: int, braid: float = 0.0) -> np.ndarray:
    """A (2 rows + 1) x (2 cols + 1) perfect maze grown by randomised Prim; ``braid``: the
    chance that a wall between two corridor cells in line is knocked out (a loop)."""
    rng = np.random.default_rng(seed)
    grid = np.full((2 * rows + 1, 2 * cols + 1), "#")
    grid[1, 1] = "."
    frontier = [(1, 1, dr, dc) for dr, dc in STEPS]
    while frontier:
        r, c, dr, dc = frontier.pop(int(rng.integers(len(frontier))))
        nr, nc = r + 2 * dr, c + 2 * dc
        if 0 < nr < grid.shape[0] - 1 and 0 < nc < grid.shape[1] - 1 and grid[nr, nc] == "#":
            grid[r + dr, c + dc] = grid[nr, nc] = "."
            frontier += [(nr, nc, sr, sc) for sr, sc in STEPS]
    for r in range(1, grid.shape[0] - 1):
        for c in range(1, grid.shape[1] - 1):
            if grid[r, c] == "#" and rng.random() < braid:
                vertical = grid[r - 1, c] == grid[r + 1, c] == "." != grid[r, c - 1]
                horizontal = grid[r, c - 1] == grid[r, c + 1] == "." != grid[r - 1, c]
                if (vertical and grid[r, c + 1] == "#") or (horizontal and grid[r + 1, c] == "#"):
                    grid[r, c] = "."
    return grid


def rooms(height: int, width: int, room_h: int, room_w: int, seed: int) -> np.ndarray:
    """Rooms of ``room_h`` x ``room_w`` cells behind one-cell walls, one door to the right and
    one down from each room, at a random place along the wall."""
    rng = np.random.default_rng(seed)
    grid = np.full((height, width), ".")
    grid[[0, -1], :] = grid[:, [0, -1]] = "#"
    wall_rows = list(range(room_h + 1, height - 1, room_h + 1))
    wall_cols = list(range(room_w + 1, width - 1, room_w + 1))
    grid[wall_rows, :] = "#"
    grid[:, wall_cols] = "#"
    row_edges, col_edges = [0, *wall_rows, height - 1], [0, *wall_cols, width - 1]
    for i in range(len(row_edges) - 1):
        for j in range(len(col_edges) - 1):
            top, bottom = row_edges[i] + 1, row_edges[i + 1]
            left, right = col_edges[j] + 1, col_edges[j + 1]
            if j < len(col_edges) - 2:
                grid[rng.integers(top, bottom), col_edges[j + 1]] = "."
            if i < len(row_edges) - 2:
                grid[row_edges[i + 1], rng.integers(left, right)] = "."
    return grid


def place(grid: np.ndarray, goals: int, seed: int) -> np.ndarray:
    """A start and ``goals`` training goals on free cells drawn at random, each goal at least
    3 moves from the start."""
    rng = np.random.default_rng(seed + 100)
    free = [tuple(int(v) for v in cell) for cell in np.argwhere(grid == ".")]
    start = free[rng.integers(len(free))]
    spec = MazeSpec(grid == "#", (start,))
    from_start = spec.distances[spec.index(start)]  # -1 where unreachable
    far = [cell for cell in free if from_start[spec.index(cell)] >= 3]
    grid = grid.copy()
    grid[start] = "S"
    for i in rng.choice(len(far), goals, replace=False):
        grid[far[i]] = "G"
    return grid


MAZES = {  # name: (grid, training goals, placement seed)
    **{f"prim25_s{s}": (lambda s=s: prim(12, 12, s), 8, s) for s in (7, 11, 12, 13, 14)},
    "braid23": (lambda: prim(11, 11, 3, braid=0.3), 4, 3),
    "wide11x33": (lambda: prim(5, 16, 9, braid=0.15), 8, 9),
    "rooms15x27": (lambda: rooms(15, 27, 4, 5, 5), 8, 5),
    "rooms25_4x4": (lambda: rooms(25, 25, 5, 5, 11), 4, 11),
}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, (draw, goals, seed) in MAZES.items():
        grid = place(draw(), goals, seed)
        (out / f"{name}.txt").write_text("\n".join("".join(row) for row in grid) + "\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
