"""Result tables: one ``Table`` (columns + rows + notes) written as Markdown (rounded as the paper prints), CSV and
JSON (full precision). Evaluation runs and studies build their rows; this module only formats and writes them.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from visynth.base.io import atomic_write
from visynth.eval.metrics import METRIC_KEYS, METRIC_UNITS

# How the paper prints each metric: two decimals in mm and 1/km, three for the relative errors.
METRIC_DECIMALS = {"mae": 2, "rmse": 2, "imae": 2, "irmse": 2, "iabsrel": 3, "absrel": 3, "delta1": 3}
METRIC_HEADERS = {
    "mae": "MAE",
    "rmse": "RMSE",
    "imae": "iMAE",
    "irmse": "iRMSE",
    "iabsrel": "iAbsRel",
    "absrel": "AbsRel",
    "delta1": "δ<1.25",
}
MISSING = "—"


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    decimals: int | None = None  # None: printed as is

    def cell(self, value: Any) -> str:
        if value is None or value == "":
            return MISSING
        if isinstance(value, float) and math.isnan(value):
            return MISSING
        if self.decimals is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            return f"{value:.{self.decimals}f}"
        return str(value)


def metric_columns(keys: tuple[str, ...] = METRIC_KEYS) -> list[Column]:
    """One column per metric, headed with its unit."""
    columns = []
    for key in keys:
        unit = METRIC_UNITS[key]
        header = METRIC_HEADERS[key] + (f" [{unit}]" if unit and unit != "fraction" else "")
        columns.append(Column(key, header, METRIC_DECIMALS[key]))
    return columns


@dataclass
class Table:
    title: str
    columns: list[Column]
    rows: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, **row: Any) -> None:
        self.rows.append(row)

    def to_markdown(self) -> str:
        out = [f"## {self.title}", ""]
        out.append("| " + " | ".join(c.header for c in self.columns) + " |")
        out.append("|" + "|".join("---" for _ in self.columns) + "|")
        for row in self.rows:
            out.append("| " + " | ".join(_escape(c.cell(row.get(c.key))) for c in self.columns) + " |")
        if self.notes:
            out.append("")
            out.extend(f"- {note}" for note in self.notes)
        return "\n".join(out) + "\n"

    def to_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow([c.key for c in self.columns])
        for row in self.rows:
            writer.writerow([_csv_value(row.get(c.key)) for c in self.columns])
        return buffer.getvalue()

    def to_json(self, **extra: Any) -> str:
        payload = {
            "title": self.title,
            "columns": [c.key for c in self.columns],
            "rows": self.rows,
            "notes": self.notes,
            **extra,
        }
        return json.dumps(_plain(payload), indent=1, allow_nan=False) + "\n"

    def write(self, out_dir: str | os.PathLike, stem: str, **json_extra: Any) -> dict[str, Path]:
        """<stem>.md, <stem>.csv and <stem>.json in out_dir (each written atomically)."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = {"markdown": out_dir / f"{stem}.md", "csv": out_dir / f"{stem}.csv", "json": out_dir / f"{stem}.json"}
        write_text(paths["markdown"], self.to_markdown())
        write_text(paths["csv"], self.to_csv())
        write_text(paths["json"], self.to_json(**json_extra))
        return paths


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)  # repr round-trips a float exactly
    return str(value)


def _plain(value: Any) -> Any:
    """JSON-ready: NaN -> None, numpy scalars -> Python, tuples -> lists."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_text(path: Path, text: str) -> None:
    atomic_write(path, text)


def read_csv_rows(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a CSV this module wrote (values as strings; floats parse back exactly with float())."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
