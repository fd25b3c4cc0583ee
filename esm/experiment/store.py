"""The run store: one folder per run, nothing lost.

Layout of a run folder:
  run.db            SQLite (WAL): `meta` (key/value), `evaluations` (one row per flight of one
                    candidate), `attempts` (every attempt of every flight, erroneous ones included)
  checkpoint.json   optimiser + population + progress after the last finished generation,
                    replaced atomically (write checkpoint.json.tmp, fsync, rename)
  mission.yaml      the resolved mission (JSON text, which is YAML) and `acceptance.yaml`
  rig.yaml          a copy of the rig profile
  summary.json      written when the run ends

An evaluation's key is (kind, stage, generation, individual, flight); kind is `accept` for
bootstrap acceptance flights (generation = bootstrap batch) and `eval` for stage flights (flight 0
is the first, 1.. the re-evaluations). The key is UNIQUE: a resumed run can neither lose nor
duplicate an evaluation. Rows are committed before the optimiser is told.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from esm.engine.records import Outcome, VehicleRecord

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS evaluations (
  id INTEGER PRIMARY KEY,
  run TEXT NOT NULL, kind TEXT NOT NULL, stage INTEGER NOT NULL, stage_name TEXT NOT NULL,
  generation INTEGER NOT NULL, individual INTEGER NOT NULL, flight INTEGER NOT NULL,
  gains TEXT NOT NULL, cr REAL, f REAL,
  fitness REAL, components TEXT, completed INTEGER NOT NULL, outcome TEXT, reason TEXT,
  attempts INTEGER NOT NULL, erroneous INTEGER NOT NULL, final_state TEXT,
  seed INTEGER NOT NULL, rig_sha256 TEXT NOT NULL, mission_sha256 TEXT NOT NULL,
  sim_s REAL, wall_s REAL,
  UNIQUE (kind, stage, generation, individual, flight)
);
CREATE TABLE IF NOT EXISTS attempts (
  evaluation INTEGER NOT NULL REFERENCES evaluations(id), k INTEGER NOT NULL,
  outcome TEXT, reason TEXT, fitness REAL, scored INTEGER NOT NULL, start_s REAL, end_s REAL,
  PRIMARY KEY (evaluation, k)
);
"""

Key = tuple[str, int, int, int, int]


@dataclass(frozen=True)
class Flight:
    """One stored flight of one candidate (what the experiment needs back from the store)."""

    fitness: float | None  # None: no scored attempt (every attempt erroneous)
    completed: bool
    outcome: str | None
    reason: str | None
    erroneous: int


def flight_from_record(rec: VehicleRecord) -> Flight:
    res = rec.result
    erroneous = sum(a.outcome is Outcome.ERRONEOUS for a in rec.attempts)
    if res is None:
        last = rec.attempts[-1] if rec.attempts else None
        return Flight(None, False, last.outcome.value if last and last.outcome else None,
                      last.reason if last else rec.final_state, erroneous)
    return Flight(float(res.fitness), res.outcome is Outcome.COMPLETED, res.outcome.value if res.outcome else None,
                  res.reason, erroneous)


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: test hook: ESM_KILL_AT="point:n" SIGKILLs this process at the n-th time `point` is reached
_KILL = os.environ.get("ESM_KILL_AT", "")
_hits: dict[str, int] = {}


def kill_point(point: str) -> None:
    if not _KILL:
        return
    name, _, count = _KILL.partition(":")
    if name != point:
        return
    _hits[point] = _hits.get(point, 0) + 1
    if _hits[point] == int(count or 1):
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


class RunStore:
    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.folder / "run.db", isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.executescript(SCHEMA)

    def close(self) -> None:
        self.db.close()

    # -- meta ------------------------------------------------------------------------------------
    def get_meta(self, key: str, default: Any = None) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else default

    def set_meta(self, **values: Any) -> None:
        with self.db:
            self.db.execute("BEGIN")
            self.db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                                [(k, json.dumps(v)) for k, v in values.items()])

    # -- evaluations -----------------------------------------------------------------------------
    def lookup(self, keys: list[Key]) -> dict[Key, Flight]:
        out: dict[Key, Flight] = {}
        for key in keys:
            row = self.db.execute(
                "SELECT fitness, completed, outcome, reason, erroneous FROM evaluations "
                "WHERE kind = ? AND stage = ? AND generation = ? AND individual = ? AND flight = ?", key).fetchone()
            if row:
                out[key] = Flight(row[0], bool(row[1]), row[2], row[3], row[4])
        return out

    def add(self, rows: list[dict[str, Any]], records: list[VehicleRecord]) -> None:
        """Commit flights (one transaction): `rows` hold the evaluation columns, `records` the
        engine's records (attempts are taken from them)."""
        cols = ["id", "run", "kind", "stage", "stage_name", "generation", "individual", "flight", "gains", "cr", "f",
                "fitness", "components", "completed", "outcome", "reason", "attempts", "erroneous", "final_state",
                "seed", "rig_sha256", "mission_sha256", "sim_s", "wall_s"]
        sql = f"INSERT INTO evaluations ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})"
        self.db.execute("BEGIN")
        try:
            for row, rec in zip(rows, records, strict=True):
                cur = self.db.execute(sql, [row.get(c) for c in cols])
                self.db.executemany(
                    "INSERT INTO attempts VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                    [(cur.lastrowid, k, a.outcome.value if a.outcome else None, a.reason, a.fitness, int(a.scored),
                      a.start_s, a.end_s) for k, a in enumerate(rec.attempts)])
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        kill_point("commit")

    def next_id(self) -> int:
        """The id the next added evaluation gets (rows of one `add` get consecutive ids in order):
        the stable trial id telemetry logs and `esm replay --trial` takes."""
        return int(self.db.execute("SELECT COALESCE(MAX(id), 0) + 1 FROM evaluations").fetchone()[0])

    def flights_of(self, kind: str, stage: int, generation: int) -> list[dict[str, Any]]:
        """Every stored flight of one generation (first flights and re-evaluations), by id."""
        cur = self.db.execute("SELECT * FROM evaluations WHERE kind = ? AND stage = ? AND generation = ? ORDER BY id",
                              (kind, stage, generation))
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]

    def count(self, kind: str | None = None) -> int:
        if kind is None:
            return self.db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
        return self.db.execute("SELECT COUNT(*) FROM evaluations WHERE kind = ?", (kind,)).fetchone()[0]

    def rows(self) -> list[dict[str, Any]]:
        cur = self.db.execute("SELECT * FROM evaluations ORDER BY kind, stage, generation, individual, flight")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]

    # -- checkpoint ------------------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path:
        return self.folder / "checkpoint.json"

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        write_atomic(self.checkpoint_path, json.dumps(state), point="checkpoint")

    def load_checkpoint(self) -> dict[str, Any] | None:
        p = self.checkpoint_path
        return json.loads(p.read_text()) if p.is_file() else None


def write_atomic(path: Path, text: str, point: str | None = None) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        if point:
            kill_point(point + "_tmp")
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    if point:
        kill_point(point)
