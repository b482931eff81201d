"""A campaign's rows as stored: the columns, the canonical JSON and its checksum, the typed cells, reading
a store's rows back and the CSV export."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import FlexarmError
from .campaign import PARAMETERS


class StoreError(FlexarmError, OSError):
    """The store cannot be read (damaged beyond salvage) or written (the disk is full, an I/O error); the message
    names the file, the cause and what to do. The rows stored before it stay stored."""

STORE_NAME = "trials.sqlite"
SCHEMA_VERSION = 1

ID_COLUMNS = ("trial_id", "case", "controller", "scenario", "campaign_seed", "spawn_key", "status", "error",
              "trial_wall_s")
METRIC_COLUMNS = (
    "pendulum_frequency_hz", "payload", "payload_locked", "pendulum_length_m", "duration_s", "excitation_time_s",
    "swaps", "n_swaps", "swaps_before_excitation", "detection_delay_s", "swap_delay_s", "identified_frequency_hz",
    "frequency_error_pct", "pendulum_peak_rad", "pendulum_settling_time_s", "pendulum_decay_rate_per_s",
    "pendulum_decay_from_s", "pendulum_envelope_floor_rad", "pendulum_final_rms_rad", "payload_rms_error_m",
    "payload_max_error_m", "payload_final_error_m", "slew_final_error_m", "slew_time_to_1cm_s", "slew_overshoot_m",
    "peak_torque_n_m", "torque_rms_n_m", "saturated_fraction", "max_deflection_m", "vision_lost_samples",
    "controllers_used", "final_controller", "wall_time_s", "setup_time_s", "real_time_factor",
)
_TEXT = {"trial_id", "controller", "scenario", "status", "error", "param_payload", "payload", "final_controller"}


def columns() -> list[str]:
    """The CSV columns: identity, ``param_*`` for every parameter, the metrics, and ``other_metrics`` (JSON of
    any metric not listed, should ``flexarm.sim`` add one)."""
    return [*ID_COLUMNS, *(f"param_{k}" for k in PARAMETERS), *METRIC_COLUMNS, "other_metrics"]


# -- the one form of a row -------------------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """JSON-safe: non-finite floats as None, tuples as lists, NumPy scalars and arrays as Python values."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, str | int | bool):
        return value
    if hasattr(value, "tolist"):  # numpy scalar or array
        return _plain(value.tolist())
    raise TypeError(f"a row value must be JSON data, got {type(value).__name__}: {value!r}")


def canonical_json(row: dict[str, Any]) -> str:
    """The row as canonical JSON text (sorted keys, no spaces, non-finite floats as null)."""
    return json.dumps(_plain(row), sort_keys=True, separators=(",", ":"), allow_nan=False)


def row_checksum(fingerprint: str, trial_id: str, row_json: str) -> str:
    """SHA-256 (hex) of the campaign fingerprint, the trial id and the row's JSON text."""
    return hashlib.sha256("\0".join((fingerprint, trial_id, row_json)).encode()).hexdigest()


def _complete(row: dict[str, Any]) -> dict[str, Any]:
    out = dict.fromkeys(columns()[:-1])
    out.update(row)
    return out


def as_stored(row: dict[str, Any]) -> dict[str, Any]:
    """The row as it reads back from the store (and from ``trials.csv``): every column present (None where
    empty), NaN and infinities as None, tuples as lists."""
    return _complete(json.loads(canonical_json(row)))


# -- the CSV export --------------------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    return json.dumps(value, allow_nan=False)


def _decode(name: str, text: str) -> Any:
    if text == "":
        return None
    if name in _TEXT:
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The complete rows of a ``trials.csv`` export (a line cut short is ignored), values decoded.

    The cells are read as they are: a cell edited by hand comes back edited (``flexarm.sweep.summarize``
    counts the cells it cannot use); the rows a sweep trusts are those of its store.
    """
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    rows = []
    for cells in reader:
        if len(cells) != len(header):
            continue
        row = {h: _decode(h, c) for h, c in zip(header, cells, strict=True)}
        extra = row.pop("other_metrics", None)
        if isinstance(extra, dict):
            row.update(extra)
        rows.append(row)
    return rows


def export_csv(rows: Iterable[dict[str, Any]], path: Path) -> Path:
    """Write the rows as CSV (columns ``columns()``) to ``path`` atomically (a temporary file, then a rename)."""
    cols = columns()
    known = set(cols)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", encoding="utf-8", newline="") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(cols)
            for row in rows:
                extra = {k: v for k, v in row.items() if k not in known}
                writer.writerow([_cell(row.get(c)) for c in cols[:-1]] + [_cell(extra) if extra else ""])
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(path)
    except OSError as exc:  # a full disk: no half-written temporary file left behind, the error names the export
        tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    return path
