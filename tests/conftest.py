import os

os.environ.setdefault("MPLBACKEND", "Agg")


import pytest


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
