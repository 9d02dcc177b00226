"""Run traces: one CSV row per bus cycle, written as the run goes and flushed on every exit path.

Columns (n = number of joints; angles in rad, torques in N·m, positions in m):
``t`` (s); ``qd1..qdn`` desired joints; ``q1..qn`` measured joints; ``v1..vn`` measured joint
velocities (rad/s); ``tau1..taun`` commanded joint torques; ``e1..en`` following errors
(desired − measured); ``x y z`` TCP position (m) and ``a e r`` Z-Y-Z Euler angles (deg);
``line`` the program line being executed (0 when none); ``io`` the I/O changes of this cycle,
``;``-separated as ``$DOUT[1]=1``. With a work cell, ``extra`` columns follow: ``clearance_m``
(smallest link–obstacle clearance, m; empty without obstacles) and ``f_n`` (the force sensor's
normal contact force, N).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

__all__ = ["TraceRow", "TraceWriter", "read_trace", "trace_columns"]


def trace_columns(n: int) -> list[str]:
    """Header of a trace for an n-joint arm."""
    cols = ["t"]
    for prefix in ("qd", "q", "v", "tau", "e"):
        cols += [f"{prefix}{i}" for i in range(1, n + 1)]
    return [*cols, "x", "y", "z", "a", "e_", "r", "line", "io"]


@dataclass(frozen=True)
class TraceRow:
    """The state of one bus cycle (arrays (n,), pose (6,) as x y z m, a e r deg)."""

    t: float
    q_desired: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tcp: np.ndarray
    line: int = 0
    io: str = ""
    extra: tuple[float, ...] = ()


class TraceWriter:
    """CSV trace writer; use as a context manager so the file is closed on any exit."""

    FLUSH_EVERY = 256

    def __init__(self, path: str | Path, n: int, extra: tuple[str, ...] = ()):
        self.path = Path(path)
        self.n = n
        self._file: TextIO = self.path.open("w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._file)
        self._csv.writerow([*trace_columns(n), *extra])
        self._rows = 0

    def write(self, row: TraceRow) -> None:
        """Append one row."""
        err = row.q_desired - row.q
        values = [f"{row.t:.6f}"]
        for arr in (row.q_desired, row.q, row.qd, row.tau, err):
            values += [f"{v:.9g}" for v in arr]
        values += [f"{v:.9g}" for v in row.tcp]
        values += [str(row.line), row.io]
        values += ["" if v != v else f"{v:.9g}" for v in row.extra]  # NaN: empty
        self._csv.writerow(values)
        self._rows += 1
        if self._rows % self.FLUSH_EVERY == 0:
            self._file.flush()

    @property
    def rows(self) -> int:
        return self._rows

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_trace(path: str | Path) -> dict[str, np.ndarray | list[str]]:
    """Read a trace back: numeric columns as float arrays, ``io`` as a list of strings."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    out: dict[str, np.ndarray | list[str]] = {}
    for k, name in enumerate(header):
        col = [r[k] for r in rows]
        out[name] = col if name == "io" else np.array([float(v) if v else np.nan for v in col])
    return out
