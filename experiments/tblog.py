"""TensorBoard event files in every run directory (``RUN/tb``), so ``tensorboard --logdir runs/``
shows runs and sweeps live. Each evaluation row is written as scalars at its env step."""

from __future__ import annotations

from numbers import Real
from pathlib import Path


class TensorBoardLog:
    """Every numeric value of a metrics row (lists element by element) under ``eval/``."""

    def __init__(self, run_dir: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(Path(run_dir) / "tb"))

    def row(self, row: dict, step: int) -> None:
        for key, value in row.items():
            values = value if isinstance(value, list) else [value]
            for i, v in enumerate(values):
                if isinstance(v, Real) and not isinstance(v, bool):
                    tag = f"eval/{key}" if len(values) == 1 else f"eval/{key}/{i}"
                    self.writer.add_scalar(tag, float(v), step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
