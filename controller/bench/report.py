"""Benchmark records shared by every `vrc bench` section.

Each section (``vrc.controller.bench.<name>``) exposes ``run(quick: bool = False) -> BenchReport``.
Figures are medians (or the stated percentile) of repeated measurements, because the machines are
shared and noisy; a target, when given, is what the issue asks for.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from enum import StrEnum


class Better(StrEnum):
    """Which direction of a figure is an improvement."""

    LOWER = "lower"
    HIGHER = "higher"


@dataclass(frozen=True)
class BenchRow:
    """One measured figure: ``value`` in ``unit``, compared with an optional ``target``."""

    metric: str
    value: float
    unit: str
    target: float | None = None
    better: Better = Better.LOWER

    @property
    def meets_target(self) -> bool | None:
        """True/False against the target, None when there is no target."""
        if self.target is None:
            return None
        if self.better is Better.LOWER:
            return self.value <= self.target
        return self.value >= self.target


@dataclass(frozen=True)
class BenchReport:
    """The figures of one benchmark section."""

    section: str
    rows: tuple[BenchRow, ...]
    notes: str = ""

    def to_json_obj(self) -> dict:
        """A JSON-serializable dict: {metric: {value, unit, target, better, ok}}."""
        out = {}
        for row in self.rows:
            d = asdict(row)
            d.pop("metric")
            d["better"] = str(row.better)
            d["ok"] = row.meets_target
            out[row.metric] = d
        return {"section": self.section, "results": out, "notes": self.notes}

    def to_text(self) -> str:
        """A human-readable table."""
        width = max((len(r.metric) for r in self.rows), default=10)
        lines = [f"== vrc bench {self.section} =="]
        for r in self.rows:
            target = ""
            if r.target is not None:
                op = "<=" if r.better is Better.LOWER else ">="
                verdict = "ok" if r.meets_target else "MISSED"
                target = f"   (target {op} {r.target:g} {r.unit}: {verdict})"
            lines.append(f"  {r.metric:<{width}}  {r.value:12.3f} {r.unit}{target}")
        if self.notes:
            lines.append(f"  {self.notes}")
        return "\n".join(lines)


def dumps(reports: list[BenchReport]) -> str:
    """One JSON object for `--json`: {section: report}."""
    return json.dumps({r.section: r.to_json_obj() for r in reports}, indent=2)
