"""The durable ledger: one SQLite file per output folder (``ledger.sqlite``, WAL mode).

Tables
------
``runs``          id, mode, criterion, seed, subject (JSON), config (JSON snapshot),
                  config_digest, schema_version, status, generations, pop_size, created
``evaluations``   run_id, generation, individual, B, K, passive, margin, tau_rms, T_total,
                  unstable, reason, completed, seed (JSON), created; one row per movement
``traces``        run_id, generation, individual, data (``.npz`` bytes of the movement's
                  time series)
``checkpoints``   run_id, generation, algorithm (standard-library pickle after ``tell``)
``events``        run_id, created, text (resumes, forced config changes, stops)

Every write is its own transaction with ``synchronous=FULL``: when a call returns, the row is
on disk and survives a SIGKILL of the process.
"""

from __future__ import annotations

import io
import json
import sqlite3
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wristsim.errors import InputError

__all__ = ["LEDGER_NAME", "SCHEMA_VERSION", "Ledger", "LedgerError"]

LEDGER_NAME = "ledger.sqlite"
SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    mode TEXT NOT NULL, criterion TEXT NOT NULL, seed INTEGER NOT NULL,
    subject TEXT NOT NULL, config TEXT NOT NULL, config_digest TEXT NOT NULL,
    schema_version INTEGER NOT NULL, status TEXT NOT NULL,
    generations INTEGER NOT NULL, pop_size INTEGER NOT NULL, created REAL NOT NULL);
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
"""

EVAL_COLUMNS = ("run_id", "generation", "individual", "B", "K", "passive", "margin",
                "tau_rms", "T_total", "unstable", "reason", "completed", "seed", "created")


class LedgerError(InputError, RuntimeError):
    """The ledger file is unusable, or a run is not in it."""


class Ledger:
    """The SQLite ledger of one output folder.

    Parameters
    ----------
    path : str or Path
        The ``.sqlite`` file (created with its schema if missing).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            self.db.executescript(_SCHEMA)
            row = self.db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            if row is None:
                self.db.execute("INSERT INTO meta VALUES ('schema_version', ?)",
                                (str(SCHEMA_VERSION),))
            elif int(row[0]) != SCHEMA_VERSION:
                raise LedgerError(f"{self.path}: schema version {row[0]}, this wristsim "
                                  f"writes {SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            raise LedgerError(f"{self.path}: not a usable ledger ({exc})") from None
        self.db.row_factory = sqlite3.Row

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- runs ---------------------------------------------------------------------------
    def create_run(self, mode: str, criterion: str, seed: int, subject: Mapping[str, Any],
                   config: Mapping[str, Any], config_digest: str, generations: int,
                   pop_size: int) -> int:
        """Insert a run (status ``running``) and return its id."""
        cur = self.db.execute(
            "INSERT INTO runs (mode, criterion, seed, subject, config, config_digest, "
            "schema_version, status, generations, pop_size, created) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?)",
            (mode, criterion, int(seed), json.dumps(subject, sort_keys=True),
             json.dumps(config, sort_keys=True), config_digest, SCHEMA_VERSION,
             int(generations), int(pop_size), time.time()))
        return int(cur.lastrowid)

    def run(self, run_id: int) -> dict[str, Any]:
        """The run's row as a dict (``subject`` and ``config`` decoded)."""
        row = self.db.execute("SELECT * FROM runs WHERE id=?", (int(run_id),)).fetchone()
        if row is None:
            known = [r[0] for r in self.db.execute("SELECT id FROM runs ORDER BY id")]
            raise LedgerError(f"run {run_id} is not in {self.path} (runs: {known or 'none'})")
        out = dict(row)
        out["subject"] = json.loads(out["subject"])
        out["config"] = json.loads(out["config"])
        return out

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
                np.savez_compressed(buf, **{k: np.asarray(v, dtype=np.float32)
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
            return {k: z[k] for k in z.files}

    # -- checkpoints --------------------------------------------------------------------
    def save_checkpoint(self, run_id: int, generation: int, blob: bytes) -> None:
        self.db.execute("INSERT OR REPLACE INTO checkpoints VALUES (?, ?, ?, ?)",
                        (int(run_id), int(generation), blob, time.time()))

    def latest_checkpoint(self, run_id: int) -> tuple[int, bytes] | None:
        row = self.db.execute("SELECT generation, algorithm FROM checkpoints WHERE run_id=? "
                              "ORDER BY generation DESC LIMIT 1", (int(run_id),)).fetchone()
        return None if row is None else (int(row[0]), bytes(row[1]))


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bool):
        return int(v)
    return v

