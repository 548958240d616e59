"""The durable ledger: one SQLite file per output folder (``ledger.sqlite``, WAL mode).

Every table of the project and every SQL statement are here, behind named methods.

Tables
------
``runs``            id, mode, criterion, seed, subject (JSON), config (JSON snapshot),
                    config_digest, schema_version, status, generations, pop_size, created,
                    allow_non_passive (the rig may run controllers the criterion calls
                    non-passive: ``--allow-non-passive``)
``evaluations``     run_id, generation, individual, B, K, passive, margin, tau_rms, T_total,
                    unstable, reason, completed, seed (JSON), created; one row per movement
``traces``          run_id, generation, individual, data (``.npz`` bytes of the movement's
                    time series)
``checkpoints``     run_id, generation, algorithm (standard-library pickle after ``tell``)
``events``          run_id, created, text (resumes, forced config changes, stops)
``sweep_meta``      key, value (JSON): a sweep's spec and config (:mod:`optim.scale.sweep`)
``sweep_runs``      run_id, population, subject, seed, mode, criterion, optimizer: the
                    sweep's grid of runs
``estimates``       population, subject, B, K, repeat, tau_rms, T_total, completed: the
                    repeated movements of ``wristsim methods`` (:mod:`optim.scale.estimates`;
                    ledgers written before hold a ``reference_grid`` table instead, unused)

Every write is its own transaction with ``synchronous=FULL`` (or one of
:meth:`Ledger.transaction`): when a call returns, the row is on disk and survives a SIGKILL
of the process. A ledger of schema version 1 (no ``allow_non_passive`` column; the state was
an event text) is migrated when opened. A file that is not a wristsim ledger (no ``meta``
table with a ``schema_version``: e.g. another program's SQLite database) is refused before a
byte of it is written; a missing or empty (0-byte) file becomes a new ledger.
"""

from __future__ import annotations

import io
import json
import re
import sqlite3
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from wristsim.errors import InputError

__all__ = ["ESTIMATE_COLUMNS", "EVAL_COLUMNS", "LEDGER_NAME", "SCHEMA_VERSION", "SWEEP_KEY",
           "Ledger", "LedgerError"]

LEDGER_NAME = "ledger.sqlite"
SCHEMA_VERSION = 2
#: Trace series stored under another name: the ledgers' trace blobs keep the velocity's name
#: ``qdot``, which the simulator's and the rig's traces now call ``qvel``.
_TRACE_STORED_AS = {"qvel": "qdot"}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    mode TEXT NOT NULL, criterion TEXT NOT NULL, seed INTEGER NOT NULL,
    subject TEXT NOT NULL, config TEXT NOT NULL, config_digest TEXT NOT NULL,
    schema_version INTEGER NOT NULL, status TEXT NOT NULL,
    generations INTEGER NOT NULL, pop_size INTEGER NOT NULL, created REAL NOT NULL,
    allow_non_passive INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id), generation INTEGER NOT NULL,
    individual INTEGER NOT NULL, B REAL NOT NULL, K REAL NOT NULL,
    passive INTEGER NOT NULL, margin REAL, tau_rms REAL NOT NULL, T_total REAL NOT NULL,
    unstable INTEGER NOT NULL, reason TEXT NOT NULL, completed INTEGER NOT NULL,
    seed TEXT NOT NULL, created REAL NOT NULL,
    PRIMARY KEY (run_id, generation, individual));
CREATE TABLE IF NOT EXISTS traces (
    run_id INTEGER NOT NULL, generation INTEGER NOT NULL, individual INTEGER NOT NULL,
    data BLOB NOT NULL, PRIMARY KEY (run_id, generation, individual));
CREATE TABLE IF NOT EXISTS checkpoints (
    run_id INTEGER NOT NULL, generation INTEGER NOT NULL, algorithm BLOB NOT NULL,
    created REAL NOT NULL, PRIMARY KEY (run_id, generation));
CREATE TABLE IF NOT EXISTS events (
    run_id INTEGER NOT NULL, created REAL NOT NULL, text TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sweep_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sweep_runs (
    run_id INTEGER PRIMARY KEY REFERENCES runs(id), population TEXT NOT NULL,
    subject INTEGER NOT NULL, seed INTEGER NOT NULL, mode TEXT NOT NULL,
    criterion TEXT NOT NULL, optimizer TEXT NOT NULL,
    UNIQUE (population, subject, seed, mode, criterion, optimizer));
CREATE TABLE IF NOT EXISTS estimates (
    population TEXT NOT NULL, subject INTEGER NOT NULL, B REAL NOT NULL, K REAL NOT NULL,
    repeat INTEGER NOT NULL, tau_rms REAL NOT NULL, T_total REAL NOT NULL,
    completed INTEGER NOT NULL, PRIMARY KEY (population, subject, B, K, repeat));
"""

#: Version-1 ledgers recorded ``--allow-non-passive`` as an event starting with this text.
_V1_ALLOW_EVENT = "rig: --allow-non-passive"

SWEEP_KEY = ("population", "subject", "seed", "mode", "criterion", "optimizer")
ESTIMATE_COLUMNS = ("population", "subject", "B", "K", "repeat", "tau_rms", "T_total",
                    "completed")

_TABLES = frozenset(re.findall(r"CREATE TABLE IF NOT EXISTS (\w+)", _SCHEMA))

EVAL_COLUMNS = ("run_id", "generation", "individual", "B", "K", "passive", "margin",
                "tau_rms", "T_total", "unstable", "reason", "completed", "seed", "created")


class LedgerError(InputError, RuntimeError):
    """The ledger file is unusable, or a run is not in it."""


def _inspect(path: Path, create: bool) -> tuple[int | None, set[str]]:
    """What ``path`` holds, read without writing to it: its schema version (None: a new
    ledger) and its tables; a file that is not a wristsim ledger is refused.

    A wristsim ledger is an SQLite database whose ``meta`` table holds ``schema_version``.
    """
    if not path.exists() or (path.is_file() and path.stat().st_size == 0):
        if create:
            return None, set()
        raise LedgerError(f"{path}: no ledger (missing or empty)")
    try:
        db = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True)
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE "
                                               "type='table'")}
            row = (db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
                   if "meta" in tables else None)
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        raise LedgerError(f"{path} is not a wristsim ledger ({exc}); left untouched: choose "
                          "another --out") from None
    if row is None:
        raise LedgerError(f"{path} is not a wristsim ledger (an SQLite database without "
                          "wristsim's meta table); left untouched: choose another --out")
    try:
        version = int(row[0])
    except ValueError:
        version = -1
    if version not in (1, SCHEMA_VERSION):
        raise LedgerError(f"{path}: schema version {row[0]}, this wristsim reads 1 and "
                          f"{SCHEMA_VERSION}")
    return version, tables


class Ledger:
    """The SQLite ledger of one output folder.

    Parameters
    ----------
    path : str or Path
        The ``.sqlite`` file.
    create : bool
        Create the ledger if ``path`` is missing or an empty (0-byte) file; without it,
        ``path`` must hold a ledger already (``--resume``, reports).

    Raises
    ------
    LedgerError
        ``path`` is not a wristsim ledger (another program's SQLite database, or not a
        database), or its schema version is not one this wristsim reads. The file is
        inspected read-only first and refused untouched.
    """

    def __init__(self, path: str | Path, *, create: bool = True) -> None:
        self.path = Path(path)
        version, tables = _inspect(self.path, create)       # reads only: refuses, or goes on
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
            self.db.execute("PRAGMA synchronous=FULL")
            if version != SCHEMA_VERSION or not _TABLES <= tables:
                # the tables and the version stamp in one transaction: a file killed half-way
                # holds all of them or none (0 bytes)
                self.db.executescript(f"BEGIN IMMEDIATE; {_SCHEMA} INSERT OR IGNORE INTO meta "
                                      f"VALUES ('schema_version', '{SCHEMA_VERSION}'); COMMIT;")
                self.db.execute("PRAGMA journal_mode=WAL")
            self._check_version()
        except sqlite3.DatabaseError as exc:
            raise LedgerError(f"{self.path}: not a usable ledger ({exc})") from None
        self.db.row_factory = sqlite3.Row

    def _check_version(self) -> None:
        """Migrate a version-1 ledger (:func:`_inspect` refused any other version)."""
        if self._version() == 1:
            with self.transaction():
                if self._version() == 1:    # another process may have migrated it meanwhile
                    self._migrate_v1()

    def _version(self) -> int | None:
        row = self.db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        return None if row is None else int(row[0])

    def _migrate_v1(self) -> None:
        """Version 1 -> 2: ``--allow-non-passive`` from its event text into its column."""
        columns = {r[1] for r in self.db.execute("PRAGMA table_info(runs)")}
        if "allow_non_passive" not in columns:
            self.db.execute("ALTER TABLE runs ADD COLUMN allow_non_passive INTEGER NOT NULL "
                            "DEFAULT 0")
        self.db.execute("UPDATE runs SET allow_non_passive=1 WHERE id IN (SELECT run_id FROM "
                        "events WHERE instr(text, ?) = 1)", (_V1_ALLOW_EVENT,))
        self.db.execute("UPDATE meta SET value=? WHERE key='schema_version'",
                        (str(SCHEMA_VERSION),))

    @contextmanager
    def transaction(self) -> Iterator[None]:
        """One write transaction (``BEGIN IMMEDIATE``): every write in it or none survives."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- runs ---------------------------------------------------------------------------
    def create_run(self, mode: str, criterion: str, seed: int, subject: Mapping[str, Any],
                   config: Mapping[str, Any], config_digest: str, generations: int,
                   pop_size: int, allow_non_passive: bool = False) -> int:
        """Insert a run (status ``running``) and return its id."""
        cur = self.db.execute(
            "INSERT INTO runs (mode, criterion, seed, subject, config, config_digest, "
            "schema_version, status, generations, pop_size, created, allow_non_passive) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?)",
            (mode, criterion, int(seed), json.dumps(subject, sort_keys=True),
             json.dumps(config, sort_keys=True), config_digest, SCHEMA_VERSION,
             int(generations), int(pop_size), time.time(), int(bool(allow_non_passive))))
        return int(cur.lastrowid)

    def run(self, run_id: int) -> dict[str, Any]:
        """The run's row as a dict (``subject`` and ``config`` decoded)."""
        row = self.db.execute("SELECT * FROM runs WHERE id=?", (int(run_id),)).fetchone()
        if row is None:
            known = [r["id"] for r in self.runs()]
            raise LedgerError(f"run {run_id} is not in {self.path} (runs: {known or 'none'})")
        return _run_row(row)

    def runs(self) -> list[dict[str, Any]]:
        """Every run's row as in :meth:`run` (id, status, mode, criterion, seed, subject,
        config, generations, pop_size, allow_non_passive, ...), ordered by id."""
        return [_run_row(r) for r in self.db.execute("SELECT * FROM runs ORDER BY id")]

    def update_run(self, run_id: int, **fields: Any) -> None:
        """Set ``status``, ``generations`` or ``config``/``config_digest`` of a run."""
        allowed = {"status", "generations", "config", "config_digest"}
        if not fields or set(fields) - allowed:
            raise ValueError(f"update_run takes {sorted(allowed)}")
        values = [json.dumps(v, sort_keys=True) if k == "config" else v
                  for k, v in fields.items()]
        sets = ", ".join(f"{k}=?" for k in fields)
        self.db.execute(f"UPDATE runs SET {sets} WHERE id=?", (*values, int(run_id)))

    def event(self, run_id: int, text: str) -> None:
        self.db.execute("INSERT INTO events VALUES (?, ?, ?)", (int(run_id), time.time(), text))

    def events(self, run_id: int) -> list[str]:
        """A run's event texts (resumes, forced changes), oldest first."""
        return [r[0] for r in self.db.execute(
            "SELECT text FROM events WHERE run_id=? ORDER BY rowid", (int(run_id),))]

    # -- evaluations --------------------------------------------------------------------
    def add_evaluation(self, row: Mapping[str, Any],
                       trace: Mapping[str, np.ndarray] | None = None) -> None:
        """Commit one evaluation (and its trace) atomically."""
        values = {**row, "created": time.time()}
        values["seed"] = json.dumps(list(values["seed"]))
        missing = [c for c in EVAL_COLUMNS if c not in values]
        if missing:
            raise ValueError(f"evaluation row lacks {missing}")
        margin = values["margin"]
        values["margin"] = None if margin is None or not np.isfinite(margin) else float(margin)
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                f"INSERT INTO evaluations ({', '.join(EVAL_COLUMNS)}) "
                f"VALUES ({', '.join('?' * len(EVAL_COLUMNS))})",
                tuple(_plain(values[c]) for c in EVAL_COLUMNS))
            if trace is not None:
                buf = io.BytesIO()
                np.savez_compressed(buf, **{_TRACE_STORED_AS.get(k, k):
                                            np.asarray(v, dtype=np.float32)
                                            for k, v in trace.items()})
                self.db.execute("INSERT INTO traces VALUES (?, ?, ?, ?)",
                                (int(row["run_id"]), int(row["generation"]),
                                 int(row["individual"]), buf.getvalue()))

    def evaluations(self, run_id: int | None = None, generation: int | None = None
                    ) -> list[dict[str, Any]]:
        """Evaluation rows in (run, generation, individual) order; ``margin`` None = -inf."""
        sql, args = "SELECT * FROM evaluations WHERE 1=1", []
        if run_id is not None:
            sql += " AND run_id=?"
            args.append(int(run_id))
        if generation is not None:
            sql += " AND generation=?"
            args.append(int(generation))
        rows = self.db.execute(sql + " ORDER BY run_id, generation, individual", args)
        out = []
        for r in rows:
            d = dict(r)
            d["seed"] = tuple(json.loads(d["seed"]))
            d["passive"], d["unstable"] = bool(d["passive"]), bool(d["unstable"])
            d["completed"] = bool(d["completed"])
            out.append(d)
        return out

    def trace(self, run_id: int, generation: int, individual: int) -> dict[str, np.ndarray]:
        """A movement's stored time series (float32; ``t`` [s], angles [rad], torques [Nm])."""
        row = self.db.execute("SELECT data FROM traces WHERE run_id=? AND generation=? AND "
                              "individual=?", (run_id, generation, individual)).fetchone()
        if row is None:
            raise LedgerError(f"no trace for run {run_id} generation {generation} "
                              f"individual {individual}")
        with np.load(io.BytesIO(row[0])) as z:
            read_as = {v: k for k, v in _TRACE_STORED_AS.items()}
            return {read_as.get(k, k): z[k] for k in z.files}

    # -- checkpoints --------------------------------------------------------------------
    def save_checkpoint(self, run_id: int, generation: int, blob: bytes) -> None:
        self.db.execute("INSERT OR REPLACE INTO checkpoints VALUES (?, ?, ?, ?)",
                        (int(run_id), int(generation), blob, time.time()))

    def latest_checkpoint(self, run_id: int) -> tuple[int, bytes] | None:
        row = self.db.execute("SELECT generation, algorithm FROM checkpoints WHERE run_id=? "
                              "ORDER BY generation DESC LIMIT 1", (int(run_id),)).fetchone()
        return None if row is None else (int(row[0]), bytes(row[1]))

    # -- read-outs for Table I and its reports
    def table1_records(self) -> list[dict[str, Any]]:
        """Every movement as a Table I record (:mod:`wristsim.table1`): its evaluation row
        (:meth:`evaluations`) with its run's ``mode``, ``criterion``, ``run_seed`` and
        ``subject_info`` (the run's decoded subject), in (run, generation, individual) order."""
        runs = {r["id"]: r for r in self.runs()}
        return [{**e, "mode": runs[e["run_id"]]["mode"],
                 "criterion": runs[e["run_id"]]["criterion"],
                 "run_seed": runs[e["run_id"]]["seed"],
                 "subject_info": runs[e["run_id"]]["subject"]} for e in self.evaluations()]

    # -- sweeps (optim.scale) -----------------------------------------------------------
    def sweep_meta(self) -> dict[str, Any]:
        """The sweep's stored entries (``spec``, ``config``), JSON-decoded; empty if none."""
        return {k: json.loads(v) for k, v in
                self.db.execute("SELECT key, value FROM sweep_meta")}

    def set_sweep_meta(self, entries: Mapping[str, Any]) -> None:
        """Store the sweep's entries (JSON) in one transaction; an existing key is an error."""
        with self.transaction():
            for k, v in entries.items():
                self.db.execute("INSERT INTO sweep_meta VALUES (?, ?)", (k, json.dumps(v)))

    def add_sweep_run(self, run_id: int, key: Sequence[Any]) -> None:
        """Place a run in the sweep's grid; ``key`` is :data:`SWEEP_KEY`'s values."""
        self.db.execute("INSERT INTO sweep_runs VALUES (?, ?, ?, ?, ?, ?, ?)",
                        (int(run_id), *key))

    def sweep_runs(self) -> dict[int, dict[str, Any]]:
        """The sweep's runs: ``run_id -> {run_id, population, subject, seed, mode, ...}``."""
        rows = self.db.execute("SELECT * FROM sweep_runs ORDER BY run_id").fetchall()
        return {int(r["run_id"]): dict(r) for r in rows}

    def sweep_evaluation_count(self) -> int:
        """Movements in the ledger of the sweep's runs."""
        return int(self.db.execute("SELECT COUNT(*) FROM evaluations WHERE run_id IN "
                                   "(SELECT run_id FROM sweep_runs)").fetchone()[0])

    # -- the objective estimates of wristsim methods (optim.scale.estimates) --------------
    def estimate_rows(self, population: str, subject: int) -> list[dict[str, Any]]:
        """One subject's estimate repeats (:data:`ESTIMATE_COLUMNS`)."""
        rows = self.db.execute("SELECT * FROM estimates WHERE population=? AND subject=?",
                               (population, int(subject)))
        return [{**dict(r), "completed": bool(r["completed"])} for r in rows]

    def add_estimates(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Commit estimate repeats (:data:`ESTIMATE_COLUMNS`) in one transaction."""
        with self.transaction():
            for r in rows:
                self.db.execute(f"INSERT OR REPLACE INTO estimates VALUES "
                                f"({', '.join('?' * len(ESTIMATE_COLUMNS))})",
                                tuple(_plain(r[c]) for c in ESTIMATE_COLUMNS))


def _run_row(row: sqlite3.Row) -> dict[str, Any]:
    out = dict(row)
    out["subject"] = json.loads(out["subject"])
    out["config"] = json.loads(out["config"])
    out["allow_non_passive"] = bool(out["allow_non_passive"])
    return out


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bool):
        return int(v)
    return v

