"""Run logs: ``train.csv`` and ``eval.csv`` (appended and flushed per row), TensorBoard if installed."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from omegaconf import DictConfig

TRAIN_FIELDS = ["episodes", "env_steps", "wall_time", "train_return"]
EVAL_FIELDS = ["episodes", "env_steps", "wall_time", "eval_return_mean", "eval_return_std",
               "eval_final_error_mean", "eval_final_error_max", "eval_success_rate", "eval_crash_rate",
               "solved", "table2_final_error", "table2_t_reach_0_10", "table2_rmse_3d"]


class RunLog:
    """train.csv / eval.csv (appended and flushed per row) and optional TensorBoard."""

    def __init__(self, run_dir: Path, cfg: DictConfig, resume_steps: int | None):
        self.run_dir = run_dir
        self.files = {}
        for name, fields in (("train", TRAIN_FIELDS), ("eval", EVAL_FIELDS)):
            path = run_dir / f"{name}.csv"
            rows = self._kept_rows(path, fields, resume_steps)
            f = open(path, "w", newline="")
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
            f.flush()
            self.files[name] = (f, writer)
        self.tb = None
        if cfg.logger.tensorboard:
            try:   # optional: pip install -e ".[tensorboard]" (docs/training.md); silent without it
                from torch.utils.tensorboard import SummaryWriter
                self.tb = SummaryWriter(str(run_dir / "tb"))
            except ImportError:
                pass

    @staticmethod
    def _kept_rows(path: Path, fields, resume_steps):
        """On resume, keep the complete rows up to the checkpoint (a kill may cut a row)."""
        if resume_steps is None or not path.is_file():
            return []
        kept = []
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                try:
                    if None in row.values() or int(float(row["env_steps"])) > resume_steps:
                        continue
                except (TypeError, ValueError, KeyError):
                    continue
                kept.append({k: row.get(k) for k in fields})
        return kept

    def write(self, name: str, row: dict, step: int) -> None:
        f, writer = self.files[name]
        writer.writerow({k: row.get(k) for k in writer.fieldnames})
        f.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("episodes", "env_steps", "wall_time") and isinstance(v, (int, float)) \
                        and v is not None and math.isfinite(float(v)):
                    self.tb.add_scalar(f"{name}/{k}", float(v), step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.tb is not None:
            self.tb.add_scalar(tag, value, step)

    def close(self) -> None:
        for f, _ in self.files.values():
            f.close()
        if self.tb is not None:
            self.tb.close()
