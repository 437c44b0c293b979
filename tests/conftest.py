import os

os.environ.setdefault("MPLBACKEND", "Agg")


import pytest


@pytest.fixture
def refused(capsys):
    """``refused(argv, words, never=None)``: ``ihrl ARGV`` exits 2 with one line on stderr that
    contains ``words`` and no traceback, and ``never`` (an output path) was not created: the
    contract every bad input has (README, "What is guaranteed when things fail")."""
    from experiments.cli import main

    def check(argv: list[str], words: str, never=None) -> None:
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert words in err and "\n" not in err and "Traceback" not in err, err
        if never is not None:
            assert not never.exists()

    return check


@pytest.fixture(scope="session")
def arena_run(tmp_path_factory):
    """A tiny finished point-arena hierarchy run (600 env steps), shared by several tests."""
    from experiments import train_neural
    from experiments.config import from_dict

    out = tmp_path_factory.mktemp("arena-run")
    config = from_dict(
        train_neural.NeuralConfig,
        {
            "world": "point-arena",
            "codes": 2,
            "steps": 600,
            "eval_every": 300,
            "learning_starts": 200,
            "net_arch": [16, 16],
            "batch_size": 32,
            "max_episode_steps": 40,
        },
    )
    train_neural.run(train_neural.start(config, out), out, progress=False)
    return out
