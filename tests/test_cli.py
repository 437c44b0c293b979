import os
import subprocess
import sys

import pytest

from experiments.cli import main


def test_help_lists_subcommands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("mazes", "bench"):
        assert command in out


def test_help_shows_a_default_of_0_and_no_empty_list(capsys):
    """``0 in (None, False)`` is true, so a plain membership test hid every default of 0."""
    assert main(["sweep", "--help"]) == 0
    assert "over machines; ihrl compare merges the summaries (default: 0)" in " ".join(
        capsys.readouterr().out.split()
    )
    assert main(["compare", "--help"]) == 0
    assert "(default: [])" not in capsys.readouterr().out


def test_mazes_prints_layouts(capsys):
    assert main(["mazes", "u_maze"]) == 0
    assert "#S..#" in capsys.readouterr().out


def test_unknown_layout_is_a_one_line_error_with_exit_2(refused):
    refused(["mazes", "nope"], "unknown maze 'nope'")


def test_console_script_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "mazes", "bad_file.txt"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1


@pytest.mark.parametrize("unbuffered", ["1", ""])
def test_a_reader_that_leaves_early_gets_no_error_message(unbuffered):
    """``ihrl mazes | head -1``: the output stops where the reader left, with no error line
    on stderr, whether the writes meet the closed pipe at once or at the final flush."""
    read, write = os.pipe()
    os.close(read)  # the reader has left before the first line
    env = {**os.environ, "PYTHONUNBUFFERED": unbuffered}
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "mazes"],
        stdout=write,
        stderr=subprocess.PIPE,
        env=env,
    )
    os.close(write)
    assert proc.stderr == b"" and proc.returncode == 1


@pytest.mark.parametrize(
    "text, words",
    [
        ("#####\n#S.#\n#####\n", "ragged rows"),
        ("#####\n#S?G#\n#####\n", "unknown character '?'"),
        ("###\n###\n", "no free cell"),
        ("#####\n#S#G#\n#####\n", "cannot be reached"),
    ],
)
def test_malformed_maze_files_exit_2_from_the_cli(tmp_path, refused, text, words):
    maze = tmp_path / "bad.txt"
    maze.write_text(text)
    out = tmp_path / "run"
    refused(["train", "grid", "--maze", str(maze), "--out", str(out), "--no-progress"], words, out)


def test_interrupted_training_exits_130_with_the_command_that_resumes(
    tmp_path, monkeypatch, capsys
):
    """Ctrl+C during `ihrl train`: one line naming `--resume DIR`, exit 130 (the README's
    table), not a traceback or a bare exit 1."""
    from experiments import train_grid

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_grid, "run", interrupted)
    out = tmp_path / "run"
    assert main(["train", "grid", "--config", "open_4goals", "--out", str(out)]) == 130
    assert f"ihrl train grid --resume {out}" in capsys.readouterr().err


def test_an_interrupted_command_without_a_run_to_resume_exits_130_in_one_line(monkeypatch, capsys):
    from experiments import commands

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(commands, "cmd_generalize_grid", interrupted)
    assert main(["generalize", "grid"]) == 130
    assert capsys.readouterr().err == "ihrl: error: interrupted\n"
