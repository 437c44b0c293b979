"""What a finished run leaves for people to look at: figures and the training recording.

Kept apart from the training loops (which write only data: metrics, checkpoints), so they
never import matplotlib or rerun; the commands call :func:`write_artifacts` after training.
"""

from __future__ import annotations

from pathlib import Path

from experiments.settings import GridConfig


def write_artifacts(training, summary: dict, run_dir: Path) -> None:
    """``figures/*.png`` for the run's kind, and ``training.rrd`` when it kept snapshots."""
    from experiments import plots

    grid = isinstance(training.config, GridConfig)
    draw = plots.training_figures if grid else plots.neural_figures
    draw(training, summary, run_dir / "figures")
    if training.config.record_training:
        from experiments.record import save_training_recording

        save_training_recording(training, run_dir)
