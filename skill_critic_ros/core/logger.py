"""Scalar logging to TensorBoard and CSV at once (ROS-free).

The CSV has one row per ``log()`` call with a fixed column set (the union of keys seen so far is
rewritten into the header when new keys appear), so it loads directly into pandas or a spreadsheet.
"""
from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path
from typing import Mapping


class MetricLogger:
    def __init__(self, log_dir: str | os.PathLike, csv_name: str = "metrics.csv", tensorboard: bool = True):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.log_dir / csv_name
        self._columns: list[str] = ["step", "wall_time"]
        self._rows: list[dict] = []
        if self.csv_path.exists():  # resume: keep earlier rows
            with open(self.csv_path, newline="") as f:
                reader = csv.DictReader(f)
                self._columns = list(reader.fieldnames or self._columns)
                self._rows = list(reader)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.log_dir))

    def log(self, step: int, scalars: Mapping[str, float]) -> None:
        row = {"step": int(step), "wall_time": round(time.time(), 3)}
        for k, v in scalars.items():
            v = float(v)
            row[k] = v
            if self._tb is not None and math.isfinite(v):
                self._tb.add_scalar(k, v, int(step))
        new_cols = [k for k in row if k not in self._columns]
        self._rows.append(row)
        if new_cols:
            self._columns.extend(new_cols)
            self._rewrite()
        else:
            with open(self.csv_path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=self._columns).writerow(row)

    def truncate_after(self, step: int) -> None:
        """Drop rows logged after ``step`` (used when resuming from an older checkpoint)."""
        self._rows = [r for r in self._rows if int(float(r["step"])) <= step]
        self._rewrite()

    def update_step(self, step: int, values: Mapping[str, float]) -> int:
        """Overwrite ``values`` in the rows logged at ``step``, in the columns each row filled (a measurement
        redone; a column a row left empty stays empty), and rewrite the CSV atomically. Returns the number
        of rows changed. TensorBoard keeps what was logged."""
        changed = 0
        for row in self._rows_at(step):
            filled = {k: float(v) for k, v in values.items() if _filled(row, k)}
            if filled:
                row.update(filled)
                changed += 1
        if changed:
            self._rewrite()
        return changed

    def has_value(self, step: int, key: str) -> bool:
        """True if a row logged at ``step`` filled column ``key``."""
        return any(_filled(r, key) for r in self._rows_at(step))

    def _rows_at(self, step: int) -> list[dict]:
        return [r for r in self._rows if int(float(r["step"])) == int(step)]

    def _rewrite(self) -> None:
        tmp = self.csv_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self._columns)
            w.writeheader()
            for r in self._rows:
                w.writerow(r)
        os.replace(tmp, self.csv_path)

    def flush(self) -> None:
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def _filled(row: Mapping, key: str) -> bool:
    """A CSV row (read back or logged) holds a value in column ``key``."""
    return row.get(key) not in (None, "")
