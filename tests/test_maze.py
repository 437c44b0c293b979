import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.maze import MOVES, MazeError, MazeSpec, builtin_names, load_maze

TINY = """
#####
#S..#
#.#.#
#..G#
#####
"""


def test_bfs_distances_hand_checked():
    spec = MazeSpec.from_text(TINY)
    assert spec.distance((1, 1), (3, 3)) == 4
    assert spec.distance((1, 1), (1, 3)) == 2
    assert spec.distance((1, 3), (3, 1)) == 4
    assert spec.distance((2, 1), (2, 3)) == 4  # around the pillar, not through it


def test_u_maze_distance_goes_around_the_wall():
    spec = load_maze("u_maze")
    assert spec.starts == ((1, 1),) and spec.goals == ((3, 1),)
    assert spec.distance((1, 1), (3, 1)) == 6  # right 2, down 2, left 2


def test_four_rooms_doorways():
    spec = load_maze("four_rooms")
    # top-left room corner to top-right room corner: through the doorway at (3, 6)
    assert spec.distance((1, 1), (1, 11)) == 14


def test_neighbours_and_xy_mapping():
    spec = MazeSpec.from_text(TINY)
    assert sorted(spec.neighbours((1, 1))) == [(1, 2), (2, 1)]
    cells = np.array(spec.free_cells)
    assert np.array_equal(spec.xy_to_cell(spec.cell_to_xy(cells)), cells)
    # gymnasium-robotics convention: x grows with the column, y shrinks with the row
    x0, y0 = spec.cell_to_xy((1, 1))
    x1, y1 = spec.cell_to_xy((1, 2))
    x2, y2 = spec.cell_to_xy((2, 1))
    assert x1 > x0 and y1 == y0 and y2 < y0 and x2 == x0


def test_round_trip_file_spec_maze_map(tmp_path):
    path = tmp_path / "m.txt"
    path.write_text(TINY)
    spec = MazeSpec.from_file(path)
    maze_map = spec.to_maze_map()
    assert maze_map[1][1] == "r" and maze_map[3][3] == "g" and maze_map[0][0] == 1
    back = MazeSpec.from_maze_map(maze_map)
    assert np.array_equal(back.walls, spec.walls)
    assert back.starts == spec.starts and back.goals == spec.goals
    assert MazeSpec.from_text(back.to_text()).to_text() == spec.to_text()


def test_every_builtin_loads():
    names = builtin_names()
    assert {"open", "four_rooms", "u_maze", "corridors"} <= set(names)
    for name in names:
        spec = load_maze(name)
        assert spec.goals, name
        assert (spec.distances[spec.index(spec.starts[0])] >= 0).all(), f"{name} not connected"


@pytest.mark.parametrize(
    "text, words",
    [
        ("###\n#.\n###", "ragged rows"),
        ("###\n#x#\n###", "unknown character 'x'"),
        ("###\n\t#.#\n###", r"unknown character '\\t' at row 1, column 0"),  # not "ragged"
        ("###\n###", "no free cell"),
        ("#####\n#S#G#\n#####", "cannot be reached"),
    ],
)
def test_malformed_mazes_raise_one_line(text, words):
    with pytest.raises(MazeError, match=words) as info:
        MazeSpec.from_text(text)
    assert "\n" not in str(info.value)


def test_bad_cells():
    spec = MazeSpec.from_text(TINY)
    with pytest.raises(MazeError, match="inside a wall"):
        spec.check_cell((2, 2), "goal")
    with pytest.raises(MazeError, match="outside maze"):
        spec.check_cell((9, 0), "goal")
    with pytest.raises(MazeError, match="unknown maze"):
        load_maze("no_such_layout")


def test_a_maze_file_s_errors_point_to_the_file_and_its_goals_keep_it(tmp_path):
    """A cell error names the command that shows the maze: the file for a file (its stem is
    no built-in name), and a spec with other goals keeps where it came from."""
    path = tmp_path / "mine.txt"
    path.write_text(TINY)
    spec = load_maze(str(path)).with_goals([])
    assert spec.source == str(path) and spec.name == "mine"
    with pytest.raises(MazeError, match=f"see `ihrl mazes {path}`"):
        spec.check_cell((2, 2), "goal")


@st.composite
def random_mazes(draw):
    h = draw(st.integers(2, 8))
    w = draw(st.integers(2, 8))
    cells = draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))
    walls = np.array(cells).reshape(h, w)
    walls[draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))] = False
    return MazeSpec(walls, starts=())


@settings(max_examples=60, deadline=None)
@given(random_mazes())
def test_random_maze_properties(spec):
    dist = spec.distances
    assert (np.diag(dist) == 0).all()  # every free cell reaches itself
    assert np.array_equal(dist, dist.T)  # undirected grid
    # moves never enter walls and each step changes the distance by at most one
    for i, (r, c) in enumerate(spec.free_cells):
        for a, (dr, dc) in enumerate(MOVES):
            j = spec.transitions[i, a]
            assert not spec.walls[spec.free_cells[j]]
            assert spec.free_cells[j] in ((r, c), (r + dr, c + dc))
    src = np.repeat(np.arange(spec.n_states), len(MOVES))
    dst = spec.transitions.reshape(-1)
    both = (dist[:, src] >= 0) & (dist[:, dst] >= 0)
    assert (np.abs(dist[:, src] - dist[:, dst])[both] <= 1).all()


@pytest.mark.parametrize(
    "goals, words", [([(1, 2), (1, 2)], "listed twice"), ([(1, 1)], "is a start cell")]
)
def test_duplicate_goals_and_a_goal_on_the_start_are_refused(goals, words):
    spec = MazeSpec.from_text("#####\n#S..#\n#...#\n#####")
    with pytest.raises(MazeError, match=words):
        spec.with_goals(goals)
