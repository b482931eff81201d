"""Reading what a damaged store still holds: the rows of a copy whose pages SQLite can no longer open
whole, each checked against its checksum."""

from __future__ import annotations

import contextlib
import sqlite3
import tempfile
from pathlib import Path
from typing import Any

from .rows import STORE_NAME

_SQLITE_MAGIC = b"SQLite format 3\x00"
_RAW_COLUMNS = ("CAST(trial_id AS BLOB), CAST(fingerprint AS BLOB), CAST(row AS BLOB), CAST(checksum AS BLOB)")


def _text(value: Any) -> Any:
    """A value read as bytes, as text (None if it is not UTF-8); anything else as it is."""
    if isinstance(value, bytes):
        try:
            return value.decode("utf-8")
        except UnicodeDecodeError:
            return None
    return value


def _kept(value: Any) -> Any:
    """A value read as bytes, as it is kept in the ``rejected`` table: text if it is UTF-8, else the bytes."""
    text = _text(value)
    return value if text is None else text


def _shown(value: Any) -> str:
    return value.decode("utf-8", errors="replace") if isinstance(value, bytes) else str(value)


def _read_damaged(path: Path, trial_ids: list[str], *, limit: int
                  ) -> tuple[list[tuple[Any, ...]] | None, str | None, str]:
    """What can be read of a damaged store, read-only: (rows as (trial_id, fingerprint, row, checksum) bytes,
    the campaign record's fingerprint or None if unreadable, why nothing could be read).

    The file is read from a copy in a temporary directory, cut to whole pages, whose header's page count is no
    more than the pages it has (SQLite refuses a file shorter than its header says, as a truncated one is). The
    table is scanned from both ends (a scan stops at the first damaged page) and then looked up trial by trial
    through its primary key (which reaches the rows between damaged pages); rows is None when not even the
    schema or the table of trials can be read.
    """
    with tempfile.TemporaryDirectory(prefix="flexarm-salvage-") as tmp:
        copy = Path(tmp) / STORE_NAME
        try:
            data = bytearray(path.read_bytes())
            copy.write_bytes(_fit_to_length(data))
        except OSError as exc:
            return None, None, f"it cannot be read: {exc.strerror or exc}"
        return _read_copy(copy, trial_ids, limit=limit)


def _fit_to_length(data: bytearray) -> bytearray:
    """The database file cut to whole pages, its header's page count (bytes 28-31) lowered to the pages present."""
    size = int.from_bytes(data[16:18], "big")
    size = 65536 if size == 1 else size
    if len(data) < 100 or size < 512 or size & (size - 1):
        return data  # no usable header: SQLite says what is wrong
    pages = len(data) // size
    del data[pages * size:]
    if int.from_bytes(data[28:32], "big") > pages:
        data[28:32] = pages.to_bytes(4, "big")
    return data


def _read_copy(copy: Path, trial_ids: list[str], *, limit: int) -> tuple[list[tuple[Any, ...]] | None, str | None, str]:
    try:
        db = sqlite3.connect(f"{copy.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        return None, None, f"it cannot be opened: {exc}"
    db.text_factory = bytes
    try:
        try:
            names = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            db.execute("SELECT rowid FROM trials LIMIT 0").fetchall()
        except sqlite3.DatabaseError as exc:
            return None, None, f"its schema cannot be read: {exc}"
        if b"trials" not in names:
            return None, None, "it has no table of trials"
        recorded = None
        with contextlib.suppress(sqlite3.DatabaseError, ValueError):
            (value,), = db.execute("SELECT fingerprint FROM campaign").fetchall()
            recorded = _text(value)
        rows: dict[int, tuple[Any, ...]] = {}
        query = f"SELECT rowid, {_RAW_COLUMNS} FROM trials"
        for order in ("ASC", "DESC"):
            with contextlib.suppress(sqlite3.DatabaseError):
                for rowid, *raw in db.execute(f"{query} ORDER BY rowid {order}"):
                    rows.setdefault(rowid, tuple(raw))
                    if len(rows) > limit:
                        break
        seen = {_text(r[0]) for r in rows.values()}
        for trial_id in trial_ids:
            if trial_id in seen:
                continue
            with contextlib.suppress(sqlite3.DatabaseError):
                for rowid, *raw in db.execute(f"{query} WHERE trial_id = ?", (trial_id,)):
                    rows.setdefault(rowid, tuple(raw))
        return list(rows.values()), recorded, ""
    finally:
        db.close()
