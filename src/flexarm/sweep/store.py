"""The campaign store: one SQLite database per results directory, which cannot mix two campaigns.

``DIR/trials.sqlite`` (SQLite from the standard library) holds one campaign's rows. Its schema carries the
campaign's fingerprint (``Campaign.fingerprint``, SHA-256 of everything that determines the trials)::

    CREATE TABLE campaign (fingerprint TEXT PRIMARY KEY, name TEXT, info TEXT, schema_version INTEGER)
    CREATE TABLE trials (trial_id TEXT PRIMARY KEY,
                         fingerprint TEXT NOT NULL CHECK (fingerprint = '<the campaign's fingerprint>'),
                         row TEXT NOT NULL,        -- the row as canonical JSON
                         checksum TEXT NOT NULL)   -- SHA-256 of fingerprint, trial id and row
    CREATE TABLE rejected (trial_id, fingerprint, row, checksum, reason, rejected_at)

Each row is committed in its own transaction the moment it arrives: a sweep killed at any point loses no
finished trial, and its rerun repeats none (a transaction cut short is rolled back by SQLite). A write that
fails (the disk is full: SQLite's ``SQLITE_FULL``) raises ``StoreError`` naming the file, the cause and the
space left on its filesystem; the rows committed before it stay, and a rerun resumes once there is room.

Opening a directory:

- a store of another campaign (its fingerprint differs) is refused with a message naming both;
- every row is checked against the trial it claims to be: the fingerprint column, the checksum, the JSON,
  and the row's identity (case, controller, scenario, seed, every parameter) against the expanded
  campaign. A row that fails any check (edited by hand, copied in from another campaign, cut short) is
  moved to the ``rejected`` table, reported in ``notices`` and run again; it is never adopted;
- ``DIR/campaign.json`` is a readable copy of the store's campaign record: missing or corrupt, it is
  rewritten from the store (and reported); naming another campaign while no store exists, the directory is
  refused;
- a damaged store (pages SQLite cannot read, ``PRAGMA integrity_check`` not ok, text that is not UTF-8) is
  salvaged: the rows that read back intact (checksum and identity, as above) go into a new store, the rows
  read but damaged into its ``rejected`` table, and the damaged file is kept beside it, renamed
  ``trials.sqlite.damaged-<UTC time>`` and never changed; one notice says what was kept and how many trials
  run again. Damage inside a row's text only (the file's structure intact) is a row that fails its checks,
  as above. A store whose schema cannot be read at all is damaged beyond salvage: ``StoreError``, which says
  so and how to proceed (keep the file aside, run again afresh), and leaves the file as it is;
- a file that is not a store (or a store of another schema version) is refused with a message;
- a ``trials.csv`` without a store (written by an older flexarm, its rows unverifiable) is refused.

``DIR/trials.csv`` is an export of the store (``export_csv``), rewritten whole at the end of every run;
editing it changes nothing, the report is computed from the store.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sqlite3
import time
from pathlib import Path
from typing import Any

from .campaign import Campaign, CampaignError, Trial
from .rows import (  # re-exported: the row format is rows.py's
    SCHEMA_VERSION,
    STORE_NAME,
    StoreError,
    _complete,
    _plain,
    as_stored,
    canonical_json,
    columns,
    export_csv,
    read_rows,
    row_checksum,
)
from .salvage import _RAW_COLUMNS, _SQLITE_MAGIC, _kept, _read_damaged, _shown, _text

__all__ = ["STORE_NAME", "CampaignStore", "StoreError", "as_stored", "canonical_json", "columns", "read_rows",
           "row_checksum"]


# -- the store -------------------------------------------------------------------------------------------------
def _identity(trial: Trial) -> dict[str, Any]:
    """What a row must say about itself to be the row of ``trial`` (in stored form)."""
    ident = {"trial_id": trial.trial_id, "case": trial.case, "controller": trial.controller,
             "scenario": trial.scenario, "campaign_seed": trial.campaign_seed, "spawn_key": [trial.case, 1]}
    ident.update({f"param_{k}": v for k, v in trial.params.items()})
    return json.loads(canonical_json(ident))


def _campaign_info(campaign: Campaign) -> dict[str, Any]:
    return {"name": campaign.name, "fingerprint": campaign.fingerprint, "seed": campaign.seed,
            "repeats": campaign.repeats, "source": campaign.source, "controllers": list(campaign.controllers),
            "scenarios": _plain(list(campaign.scenarios)), "design": campaign.design.to_dict(),
            "store": STORE_NAME, "schema_version": SCHEMA_VERSION}


class CampaignStore:
    """The store of one campaign in ``out`` (see the module docstring): open, check, add rows, export.

    Parameters
    ----------
    out : path
        Results directory (created if missing; a file there is an error).
    campaign : Campaign
    trials : list of Trial
        ``campaign.trials()``: the rows are checked against them.

    Attributes
    ----------
    rows : dict
        trial id -> row (stored form, ``as_stored``), the rows that passed every check.
    notices : list of str
        What was found and done on opening (rows rejected, ``campaign.json`` rewritten).
    """

    def __init__(self, out: str | Path, campaign: Campaign, trials: list[Trial]) -> None:
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise CampaignError(f"--out {str(self.out)!r} is a file, not a directory")
        self.fingerprint = campaign.fingerprint
        self.info = _campaign_info(campaign)
        self.path = self.out / STORE_NAME
        self.csv_path = self.out / "trials.csv"
        self.meta_path = self.out / "campaign.json"
        self.notices: list[str] = []
        self.rows: dict[str, dict[str, Any]] = {}
        self._lock = None
        self._db: sqlite3.Connection | None = None
        self._created = False
        self._check_directory()
        self.out.mkdir(parents=True, exist_ok=True)
        self._take_lock()
        try:
            by_id = {t.trial_id: t for t in trials}
            self._open(by_id)
            self._load(by_id)
            self._write_meta()
        except BaseException:
            self.close()
            raise

    # opening
    def _check_directory(self) -> None:
        meta = self._read_meta()
        if self.path.exists():
            return  # the store decides; campaign.json is checked against it afterwards
        if isinstance(meta, dict) and meta.get("fingerprint") not in (None, self.fingerprint):
            raise CampaignError(f"{self.out} holds the results of another campaign ({meta.get('name')!r}, "
                                f"fingerprint {str(meta.get('fingerprint'))[:12]}, in campaign.json); use a new "
                                "--out directory")
        if self.csv_path.exists() and self.csv_path.stat().st_size > 0:
            raise CampaignError(f"{self.csv_path} has no store ({STORE_NAME}) beside it (written by an older "
                                "flexarm, or the store was removed): its rows cannot be checked, so they are not "
                                "adopted; use a new --out directory, or remove trials.csv to start afresh")

    def _read_meta(self) -> dict[str, Any] | str | None:
        """campaign.json parsed; None if missing; a string saying what is wrong if it is unreadable."""
        if not self.meta_path.exists():
            return None
        try:
            data = json.loads(self.meta_path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return f"unreadable ({type(exc).__name__}: {exc})"
        return data if isinstance(data, dict) else f"not a JSON object ({type(data).__name__})"

    def _take_lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        fh = (self.out / ".lock").open("a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise CampaignError(f"another sweep is writing to {self.out} (it holds {self.out / '.lock'}); wait for "
                                "it to end, or use another --out directory") from None
        self._lock = fh

    def _open(self, trials: dict[str, Trial]) -> None:
        existed = self.path.exists() and self.path.stat().st_size > 0
        what = f"{self.path} is not a flexarm campaign store"
        if not existed:
            self._fresh()
            return
        with self.path.open("rb") as fh:
            if fh.read(len(_SQLITE_MAGIC)) != _SQLITE_MAGIC:
                raise CampaignError(f"{what} (not an SQLite database); move it away or use a new --out directory")
        damage = None
        try:
            db = sqlite3.connect(self.path, isolation_level=None)
            self._db = db
            problems = [str(r[0]) for r in db.execute("PRAGMA integrity_check")]
            if problems != ["ok"]:
                more = f" (and {len(problems) - 2} more problems)" if len(problems) > 2 else ""
                damage = "; ".join(problems[:2]) + more
            else:
                db.execute("PRAGMA synchronous = FULL")
                tables = {r[0]: r[1] for r in db.execute("SELECT name, sql FROM sqlite_master WHERE type = 'table'")}
                if not {"campaign", "trials", "rejected"} <= set(tables):
                    raise CampaignError(f"{what} (tables {sorted(tables)}); move it away or use a new --out "
                                        "directory")
                head = db.execute("SELECT fingerprint, name, schema_version FROM campaign").fetchall()
        except sqlite3.DatabaseError as exc:  # pages that SQLite cannot read, text that is not UTF-8
            damage = str(exc)
        if damage is not None:
            self._salvage(trials, damage)
            return
        if len(head) != 1:
            raise CampaignError(f"{what} ({len(head)} campaign records, one expected); use a new --out directory")
        fp, name, version = head[0]
        if version != SCHEMA_VERSION:
            raise CampaignError(f"{self.path} has store schema version {version!r}, this flexarm writes "
                                f"{SCHEMA_VERSION}; use a new --out directory")
        if fp != self.fingerprint:
            raise CampaignError(f"{self.out} holds the results of another campaign ({name!r}, fingerprint "
                                f"{str(fp)[:12]}; this one is {self.info['name']!r}, {self.fingerprint[:12]}); use "
                                "a new --out directory")
        if f"'{self.fingerprint}'" not in tables["trials"]:  # a damaged schema: no row could be written
            self._salvage(trials, f"its trials table is not bound to the fingerprint {self.fingerprint[:12]} of "
                                  "its campaign record")

    def _fresh(self) -> None:
        """Create the store (the file is absent or empty); nothing is left behind if that fails."""
        try:
            db = sqlite3.connect(self.path, isolation_level=None)
            self._db = db
            db.execute("PRAGMA synchronous = FULL")
            self._create(db)
        except sqlite3.Error as exc:
            self.close_db()
            self.path.unlink(missing_ok=True)  # this call created it: it holds nothing of the user's
            raise self._write_error(exc, "cannot create the store") from None
        self._created = True

    def _salvage(self, trials: dict[str, Trial], damage: str) -> None:
        """The store is damaged: keep the file aside, start a new store with every row that reads back intact.

        Rows are read from the damaged file (read-only) by a scan from each end and by each trial's key; each
        is checked as on every opening (checksum, identity). The intact ones go into the new store, the others
        into its ``rejected`` table; the damaged file is renamed, never changed or removed.
        """
        self.close_db()
        found, recorded, unreadable = _read_damaged(self.path, list(trials), limit=4 * len(trials) + 16)
        if found is None:
            raise StoreError(f"{self.path} is damaged beyond salvage ({damage}; {unreadable}): no row can be read "
                             f"from it. Keep it aside (mv {self.path} {self.path}.damaged) and run the same command "
                             "again to run the campaign afresh, or restore it from a backup")
        good: dict[str, tuple[Any, ...]] = {}
        bad: list[tuple[Any, ...]] = []
        for raw in found:
            reason = self._check_row(trials, *raw)
            if reason is None:
                good[_text(raw[0])] = tuple(_text(v) for v in raw)
            else:
                bad.append((*map(_kept, raw), f"salvaged from a damaged store: {reason}"))
        meta = self._read_meta()
        other = recorded if recorded is not None else (meta.get("fingerprint") if isinstance(meta, dict) else None)
        if other not in (None, self.fingerprint) and not good:  # a verified row proves the store is this campaign's
            raise CampaignError(f"{self.out} holds the results of another campaign (fingerprint {str(other)[:12]}), "
                                f"and its store is damaged ({damage}); use a new --out directory")
        aside = self._move_aside()
        self._fresh()
        assert self._db is not None
        now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        try:
            with _transaction(self._db):
                self._db.executemany("INSERT INTO trials VALUES (?, ?, ?, ?)", good.values())
                self._db.executemany("INSERT INTO rejected VALUES (?, ?, ?, ?, ?, ?)", [(*b, now) for b in bad])
        except sqlite3.Error as exc:
            raise self._write_error(exc, f"cannot write the rows salvaged from {aside.name}") from None
        shown = "; ".join(f"{_shown(b[0])}: {b[4].split(': ', 1)[1]}" for b in bad[:3])
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        rejected = f", {len(bad)} damaged row(s) are kept in its 'rejected' table ({shown}{more})" if bad else ""
        self.notices.append(f"{self.path} was damaged ({damage}); the damaged file is kept as {aside.name}, unchanged; "
                            f"{len(good)} row(s) read back intact (checksums verified) are in a new store{rejected}; "
                            f"the other {len(trials) - len(good)} trial(s) of the campaign run (again)")

    def _move_aside(self) -> Path:
        """Rename the store (and any journal of it) to ``trials.sqlite.damaged-<UTC time>``; return the new path."""
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        aside = self.path.with_name(f"{self.path.name}.damaged-{stamp}")
        n = 1
        while aside.exists():
            aside = self.path.with_name(f"{self.path.name}.damaged-{stamp}-{n}")
            n += 1
        self.path.rename(aside)
        for suffix in ("-journal", "-wal", "-shm"):
            side = self.path.with_name(self.path.name + suffix)
            if side.exists():
                side.rename(aside.with_name(aside.name + suffix))
        return aside

    def _write_error(self, exc: sqlite3.Error, doing: str) -> StoreError:
        """The one-line error of a failed write: the cause (disk full: where, and how much is free)."""
        try:
            free = shutil.disk_usage(self.out).free
            room = f"{free} bytes" if free < 1 << 20 else f"{free / (1 << 20):.1f} MiB"
            room = f"; {room} free on the filesystem of {self.out}"
        except OSError:
            room = ""
        kept = f"the {len(self.rows)} row(s) stored before stay stored" if self.rows else "no row was stored yet"
        if getattr(exc, "sqlite_errorname", "") == "SQLITE_FULL":
            return StoreError(f"{doing} in {self.path}: the disk (or the database) is full (SQLite: {exc}{room}); "
                              f"{kept}: free some space and run the same command again to resume")
        return StoreError(f"{doing} in {self.path}: {exc} ({getattr(exc, 'sqlite_errorname', type(exc).__name__)}"
                          f"{room}); {kept}: run the same command again to resume once the cause is fixed")

    def _create(self, db: sqlite3.Connection) -> None:
        fp = self.fingerprint
        if not all(c in "0123456789abcdef" for c in fp):  # it goes into the schema's text
            raise ValueError(f"fingerprint must be hex, got {fp!r}")
        with _transaction(db):
            db.execute("CREATE TABLE campaign (fingerprint TEXT PRIMARY KEY, name TEXT NOT NULL, info TEXT NOT NULL, "
                       "schema_version INTEGER NOT NULL)")
            db.execute(f"CREATE TABLE trials (trial_id TEXT PRIMARY KEY, fingerprint TEXT NOT NULL CHECK "
                       f"(fingerprint = '{fp}') REFERENCES campaign (fingerprint), row TEXT NOT NULL, "
                       "checksum TEXT NOT NULL)")
            db.execute("CREATE TABLE rejected (trial_id TEXT, fingerprint TEXT, row TEXT, checksum TEXT, "
                       "reason TEXT NOT NULL, rejected_at TEXT NOT NULL)")
            db.execute("INSERT INTO campaign VALUES (?, ?, ?, ?)",
                       (fp, self.info["name"], json.dumps(self.info, sort_keys=True), SCHEMA_VERSION))

    def _load(self, trials: dict[str, Trial]) -> None:
        assert self._db is not None
        bad: list[tuple[Any, ...]] = []
        try:
            # as bytes: a damaged row may not be UTF-8, which sqlite3 cannot return as str
            for rowid, *raw in self._db.execute(f"SELECT rowid, {_RAW_COLUMNS} FROM trials"):
                reason = self._check_row(trials, *raw)
                if reason is None:
                    self.rows[_text(raw[0])] = _complete(json.loads(_text(raw[2])))
                else:
                    bad.append((rowid, *map(_kept, raw), reason))
        except sqlite3.DatabaseError as exc:  # a page that integrity_check passed and the scan could not read
            self.rows.clear()
            self._salvage(trials, str(exc))
            self._load(trials)
            return
        if bad:
            now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            try:
                with _transaction(self._db):
                    for rowid, trial_id, fp, text, checksum, reason in bad:
                        self._db.execute("INSERT INTO rejected VALUES (?, ?, ?, ?, ?, ?)",
                                         (trial_id, fp, text, checksum, reason, now))
                        self._db.execute("DELETE FROM trials WHERE rowid = ?", (rowid,))
            except sqlite3.Error as exc:
                raise self._write_error(exc, "cannot set aside the rows that failed their checks") from None
            shown = "; ".join(f"{_shown(b[1])!r}: {b[5]}" for b in bad[:5])
            more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
            self.notices.append(f"{len(bad)} row(s) of {self.path} failed their checks and will be run again, "
                                f"kept in its 'rejected' table: {shown}{more}")

    def _check_row(self, trials: dict[str, Trial], trial_id: Any, fp: Any, text: Any, checksum: Any) -> str | None:
        """None if the row is the intact row of one of ``trials``; else what is wrong with it. The values may be
        bytes (read as BLOB), as a damaged row may not be UTF-8 text."""
        for name, value in (("trial id", trial_id), ("fingerprint", fp), ("row", text), ("checksum", checksum)):
            if isinstance(value, bytes) and _text(value) is None:
                return f"damaged (its {name} is not UTF-8 text)"
        trial_id, fp, text, checksum = (_text(v) for v in (trial_id, fp, text, checksum))
        if fp != self.fingerprint:
            return f"from another campaign (fingerprint {str(fp)[:12]})"
        if not isinstance(text, str) or not isinstance(trial_id, str):
            return "malformed (not text)"
        if checksum != row_checksum(fp, trial_id, text):
            return "checksum mismatch (the row was changed after it was written)"
        try:
            row = json.loads(text)
        except json.JSONDecodeError as exc:
            return f"malformed JSON ({exc})"
        if not isinstance(row, dict):
            return "malformed (not a JSON object)"
        trial = trials.get(trial_id)
        if trial is None:
            return "not a trial of this campaign"
        for key, want in _identity(trial).items():
            if row.get(key) != want:
                return f"its {key} is {row.get(key)!r}, the trial's is {want!r}"
        if row.get("status") not in ("ok", "error"):
            return f"status {row.get('status')!r}"
        return None

    def _write_meta(self) -> None:
        meta = self._read_meta()
        if isinstance(meta, dict) and meta.get("fingerprint") == self.fingerprint:
            return
        if meta is None:
            why = "missing"
        elif isinstance(meta, str):
            why = meta
        else:
            why = f"naming another campaign ({meta.get('name')!r}, fingerprint {str(meta.get('fingerprint'))[:12]})"
        fresh = self._created and meta is None
        tmp = self.meta_path.with_name(f".campaign.json.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(self.info, indent=1) + "\n", encoding="utf-8")
            tmp.replace(self.meta_path)
        except OSError as exc:  # a full disk: as in export_csv
            tmp.unlink(missing_ok=True)
            raise OSError(exc.errno, exc.strerror, str(self.meta_path)) from None
        if not fresh:
            self.notices.append(f"{self.meta_path} was {why}; rewritten from {self.path}")

    # use
    def put(self, row: dict[str, Any]) -> dict[str, Any]:
        """Store the row (replacing an earlier row of the same trial) in one committed transaction; return it in
        stored form."""
        assert self._db is not None
        trial_id = row["trial_id"]
        text = canonical_json(row)
        try:
            with _transaction(self._db):
                self._db.execute("INSERT OR REPLACE INTO trials VALUES (?, ?, ?, ?)",
                                 (trial_id, self.fingerprint, text, row_checksum(self.fingerprint, trial_id, text)))
        except sqlite3.Error as exc:
            raise self._write_error(exc, f"cannot store the row of {trial_id}") from None
        back = _complete(json.loads(text))
        self.rows[trial_id] = back
        return back

    def export_csv(self, order: list[str] | None = None) -> Path:
        """Rewrite ``trials.csv`` from the store (in ``order`` of trial ids if given, else by trial id)."""
        ids = [i for i in order if i in self.rows] if order is not None else sorted(self.rows)
        return export_csv((self.rows[i] for i in ids), self.csv_path)

    def close_db(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    def close(self) -> None:
        self.close_db()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


@contextlib.contextmanager
def _transaction(db: sqlite3.Connection):
    db.execute("BEGIN IMMEDIATE")
    try:
        yield
        db.execute("COMMIT")
    except BaseException:
        # SQLite may have rolled the transaction back itself (a full disk does): a ROLLBACK then fails with
        # "no transaction is active", which must not replace the cause
        if db.in_transaction:
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
        raise
