"""The server's records in SQLite (WAL): jobs, plants, their traits and per-root tables.

Ids are short and typed so that a chat can name them: jobs ``j1, j2...``, plants ``p1,
p2...``. A job's plants, traits and roots are written in the same transaction that marks
it done, so a job is either done with all its plants or not done with none; a job found
``queued`` or ``running`` at start was interrupted and is queued again
(``interrupted_jobs``). Each call opens its own connection (cheap in SQLite), so worker
threads and request threads never share one.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

DB_NAME = "rootscope.sqlite"
JOB_STATES = ("queued", "running", "done", "failed")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    filename TEXT NOT NULL,
    upload TEXT NOT NULL,
    status TEXT NOT NULL,
    stage TEXT NOT NULL DEFAULT '',
    progress REAL NOT NULL DEFAULT 0,
    error TEXT,
    warnings TEXT NOT NULL DEFAULT '',
    attempts INTEGER NOT NULL DEFAULT 0,
    created REAL NOT NULL,
    started REAL,
    finished REAL
);
CREATE TABLE IF NOT EXISTS plants (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    name TEXT NOT NULL,
    kind TEXT NOT NULL,
    units TEXT NOT NULL,
    out_dir TEXT NOT NULL,
    stem TEXT NOT NULL,
    traits TEXT NOT NULL,
    record TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS traits (
    plant_id INTEGER NOT NULL REFERENCES plants(id),
    name TEXT NOT NULL,
    value REAL,
    unit TEXT NOT NULL,
    PRIMARY KEY (plant_id, name)
);
CREATE TABLE IF NOT EXISTS roots (
    plant_id INTEGER NOT NULL REFERENCES plants(id),
    root_id INTEGER NOT NULL,
    row TEXT NOT NULL,
    PRIMARY KEY (plant_id, root_id)
);
CREATE INDEX IF NOT EXISTS plants_job ON plants(job_id);
"""


def job_id(n: int) -> str:
    return f"j{n}"


def plant_id(n: int) -> str:
    return f"p{n}"


def parse_id(text: str, prefix: str) -> int | None:
    """Return the number of ``p12`` (prefix ``p``), or None for anything else."""
    if len(text) > 1 and text[0] == prefix and text[1:].isdigit():
        return int(text[1:])
    return None


def _job(row: sqlite3.Row) -> dict:
    d = dict(row)
    d["id"] = job_id(d["id"])
    return d


def _plant(row: sqlite3.Row) -> dict:
    d = dict(row)
    d["id"] = plant_id(d["id"])
    d["job_id"] = job_id(d["job_id"])
    d["traits"] = json.loads(d["traits"])
    d["record"] = json.loads(d["record"])
    return d


class Store:
    """The SQLite file ``DIR/rootscope.sqlite`` (created with its tables when missing)."""

    def __init__(self, data_dir):
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.data_dir / DB_NAME
        db = sqlite3.connect(self.path, timeout=30)
        try:
            db.execute("PRAGMA journal_mode=WAL")
            db.executescript(_SCHEMA)
        finally:
            db.close()

    @contextmanager
    def connect(self) -> Iterator[sqlite3.Connection]:
        """Yield a connection inside one transaction (committed at the end, rolled back on error)."""
        db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
        db.row_factory = sqlite3.Row
        try:
            db.execute("PRAGMA busy_timeout=30000")
            db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")
        finally:
            db.close()

    # ---- jobs

    def add_job(self, filename: str) -> str:
        """Insert a queued job for an upload; return its id (its upload path is set by ``set_upload``)."""
        with self.connect() as db:
            cur = db.execute(
                "INSERT INTO jobs (filename, upload, status, stage, created) VALUES (?, '', 'queued', 'queued', ?)",
                (filename, time.time()),
            )
            return job_id(int(cur.lastrowid or 0))

    def set_upload(self, jid: str, upload: str) -> None:
        with self.connect() as db:
            db.execute("UPDATE jobs SET upload = ? WHERE id = ?", (upload, parse_id(jid, "j")))

    def delete_job(self, jid: str) -> None:
        """Remove a job that never ran (its upload was refused)."""
        with self.connect() as db:
            db.execute("DELETE FROM jobs WHERE id = ? AND status = 'queued'", (parse_id(jid, "j"),))

    def job(self, jid: str) -> dict | None:
        n = parse_id(jid, "j")
        if n is None:
            return None
        with self.connect() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (n,)).fetchone()
            if row is None:
                return None
            out = _job(row)
            out["plants"] = [
                plant_id(r[0]) for r in db.execute("SELECT id FROM plants WHERE job_id = ? ORDER BY id", (n,))
            ]
            return out

    def jobs(self, limit: int = 200) -> list:
        """Return the newest jobs first, each with its plant ids."""
        q = (
            "SELECT jobs.*, GROUP_CONCAT(plants.id) AS plant_numbers FROM jobs LEFT JOIN plants "
            "ON plants.job_id = jobs.id GROUP BY jobs.id ORDER BY jobs.id DESC LIMIT ?"
        )
        out = []
        with self.connect() as db:
            for r in db.execute(q, (limit,)):
                j = _job(r)
                numbers = j.pop("plant_numbers")
                j["plants"] = [plant_id(int(n)) for n in numbers.split(",")] if numbers else []
                out.append(j)
        return out

    def start_job(self, jid: str) -> None:
        with self.connect() as db:
            db.execute(
                "UPDATE jobs SET status = 'running', stage = 'starting', progress = 0.02, error = NULL, "
                "attempts = attempts + 1, started = ? WHERE id = ?",
                (time.time(), parse_id(jid, "j")),
            )

    def progress(self, jid: str, stage: str, fraction: float) -> None:
        with self.connect() as db:
            db.execute(
                "UPDATE jobs SET stage = ?, progress = ? WHERE id = ? AND status = 'running'",
                (stage, float(fraction), parse_id(jid, "j")),
            )

    def fail_job(self, jid: str, message: str) -> None:
        with self.connect() as db:
            db.execute(
                "UPDATE jobs SET status = 'failed', stage = 'failed', error = ?, finished = ? WHERE id = ?",
                (message, time.time(), parse_id(jid, "j")),
            )

    def finish_job(self, jid: str, plants: list, warnings: list | None = None) -> list:
        """Record a job's plants (dicts: name, kind, units, out_dir, stem, traits, record,
        trait_rows [(name, value, unit)], roots [row dicts]) and mark it done, in one
        transaction; a plant the job recorded before (an earlier, interrupted run) is
        replaced. Return the plant ids."""
        n = parse_id(jid, "j")
        ids = []
        with self.connect() as db:
            old = [r[0] for r in db.execute("SELECT id FROM plants WHERE job_id = ?", (n,))]
            for pid in old:
                db.execute("DELETE FROM traits WHERE plant_id = ?", (pid,))
                db.execute("DELETE FROM roots WHERE plant_id = ?", (pid,))
            db.execute("DELETE FROM plants WHERE job_id = ?", (n,))
            for p in plants:
                cur = db.execute(
                    "INSERT INTO plants (job_id, name, kind, units, out_dir, stem, traits, record, created) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        n,
                        p["name"],
                        p["kind"],
                        p["units"],
                        p["out_dir"],
                        p["stem"],
                        json.dumps(p["traits"]),
                        json.dumps(p["record"], default=float),
                        time.time(),
                    ),
                )
                pid = int(cur.lastrowid or 0)
                ids.append(plant_id(pid))
                db.executemany(
                    "INSERT INTO traits (plant_id, name, value, unit) VALUES (?, ?, ?, ?)",
                    [(pid, name, value, unit) for name, value, unit in p["trait_rows"]],
                )
                db.executemany(
                    "INSERT INTO roots (plant_id, root_id, row) VALUES (?, ?, ?)",
                    [(pid, int(r["root_id"]), json.dumps(r, default=float)) for r in p["roots"]],
                )
            db.execute(
                "UPDATE jobs SET status = 'done', stage = 'done', progress = 1, finished = ?, warnings = ? "
                "WHERE id = ?",
                (time.time(), "\n".join(warnings or []), n),
            )
        return ids

    def interrupted_jobs(self) -> list:
        """Return the ids of jobs a stopped server left queued or running, marked queued again."""
        with self.connect() as db:
            rows = [r[0] for r in db.execute("SELECT id FROM jobs WHERE status IN ('queued', 'running') ORDER BY id")]
            db.execute(
                "UPDATE jobs SET status = 'queued', stage = 'queued (after a restart)', progress = 0 "
                "WHERE status IN ('queued', 'running')"
            )
        return [job_id(r) for r in rows]

    # ---- plants

    def plant(self, pid: str) -> dict | None:
        n = parse_id(pid, "p")
        if n is None:
            return None
        with self.connect() as db:
            row = db.execute("SELECT * FROM plants WHERE id = ?", (n,)).fetchone()
            return None if row is None else _plant(row)

    def plants(self) -> list:
        with self.connect() as db:
            return [_plant(r) for r in db.execute("SELECT * FROM plants ORDER BY id")]

    def trait_rows(self, pid: str) -> list:
        """Return [(name, value, unit)] of a plant, in the order they were recorded."""
        with self.connect() as db:
            q = "SELECT name, value, unit FROM traits WHERE plant_id = ? ORDER BY rowid"
            return [tuple(r) for r in db.execute(q, (parse_id(pid, "p"),))]

    def roots(self, pid: str) -> list:
        with self.connect() as db:
            q = "SELECT row FROM roots WHERE plant_id = ? ORDER BY root_id"
            return [json.loads(r[0]) for r in db.execute(q, (parse_id(pid, "p"),))]
