"""The durable experience log: every real interaction in an embedded SQLite database.

Real experience is the expensive resource (0.4 s of robot time each), so it is
written down before anything else happens with it. One log directory holds one run:

    DIR/experience.sqlite     the log (WAL mode)
    DIR/checkpoints/step-N/   agent checkpoints (``agent.save``), N = first step not included
    DIR/metrics.jsonl         per-step timing metrics (best effort, not durable)

One process writes a log at a time (the learner); the next step and the open intent
are cached in memory so the commits on the decision path are single statements.

Schema (``steps``): one row per interaction, ``step`` the PRIMARY KEY (0, 1, 2, ...
contiguous, so nothing can be stored twice). A row is written in two commits:

1. *intent* -- ``(step, episode, s, a)`` just before the action is sent (outcome
   columns NULL). At most one intent exists, always the newest row;
2. *outcome* -- ``r, s2, terminated, truncated`` the moment the observation arrives,
   committed before the agent sees it and before the next action is chosen.

After a crash the intent says which action the robot may be executing; the resumed
learner re-sends it with the same step and the robot answers from its cache (or
executes it if it never arrived), so the outcome is recovered, never duplicated. If
the robot cannot know the step (it restarted), the intent is deleted ("voided") and
the step index is reused, keeping the completed rows contiguous.

Durability: WAL with ``synchronous=NORMAL`` (default) makes every commit survive a
crash of the *process* (``kill -9``): the WAL frames are in the OS page cache before
``COMMIT`` returns. Only an OS crash or power loss can lose the last commits; use
``synchronous="FULL"`` (an fsync per commit, ~ms on ordinary disks, on the decision
path) when that matters more than latency.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sqlite3
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qorl._types import BoolArray, FloatArray, IntArray

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS steps (
    step INTEGER PRIMARY KEY,
    episode INTEGER NOT NULL,
    s INTEGER NOT NULL,
    a INTEGER NOT NULL,
    r REAL,
    s2 INTEGER,
    terminated INTEGER,
    truncated INTEGER,
    boot TEXT NOT NULL,
    robot_episode INTEGER NOT NULL,
    t_sent REAL NOT NULL,
    t_observed REAL
);
CREATE TABLE IF NOT EXISTS checkpoints (
    step INTEGER PRIMARY KEY,
    path TEXT NOT NULL,
    updates INTEGER NOT NULL,
    acted INTEGER NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    step INTEGER,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
"""

SYNCHRONOUS_MODES = ("NORMAL", "FULL")


@dataclass(frozen=True)
class Experience:
    """One completed interaction ``(s, a, r, s2)`` of the log (``episode``: the learner's)."""

    step: int
    episode: int
    s: int
    a: int
    r: float
    s2: int
    terminated: bool
    truncated: bool
    boot: str = ""
    robot_episode: int = 0


@dataclass(frozen=True)
class Intent:
    """An action that was (maybe) sent but whose outcome is not in the log yet.

    ``boot`` and ``robot_episode`` identify the robot process and its episode in which
    ``s`` was observed.
    """

    step: int
    episode: int
    s: int
    a: int
    boot: str = ""
    robot_episode: int = 0


@dataclass(frozen=True)
class Checkpoint:
    """An agent checkpoint that includes exactly the interactions ``< step``.

    ``acted``: the agent had also already chosen (``act``) the action of ``step``.
    """

    step: int
    path: Path
    updates: int
    acted: bool


class ExperienceLog:
    """SQLite experience log of one real-time run (see the module docstring).

    Args:
        directory: the run's log directory (created if missing).
        synchronous: ``"NORMAL"`` (default; durable against process crashes) or
            ``"FULL"`` (also against power loss; slower commits).
    """

    def __init__(self, directory: str | Path, *, synchronous: str = "NORMAL") -> None:
        mode = str(synchronous).upper()
        if mode not in SYNCHRONOUS_MODES:
            raise ValueError(f"synchronous must be one of {SYNCHRONOUS_MODES}, got {synchronous!r}")
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise ValueError(f"log directory {str(self.directory)!r} is not a directory")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / "experience.sqlite"
        self.checkpoint_dir = self.directory / "checkpoints"
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            journal = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"{str(self.path)!r} is not a usable experience log: {exc}") from None
        if str(journal).lower() != "wal":
            raise ValueError(f"{str(self.path)!r}: cannot enable WAL mode (got {journal!r})")
        self._db.execute(f"PRAGMA synchronous={mode}")
        # WAL checkpoints (copying the WAL into the database, with fsyncs) would run
        # inside some commit on the decision path; the learner calls maintain() in its
        # idle time instead.
        self._db.execute("PRAGMA wal_autocheckpoint=0")
        self._db.executescript(_SCHEMA)
        self.synchronous = mode
        self._refresh()

    def _refresh(self) -> None:
        """Re-read the next step and open intent (cached: one writer per log)."""
        row = self._db.execute("SELECT MAX(step) FROM steps").fetchone()
        self._next = 0 if row[0] is None else int(row[0]) + 1
        row = self._db.execute(
            "SELECT step, episode, s, a, boot, robot_episode FROM steps WHERE r IS NULL "
            "ORDER BY step DESC LIMIT 1"
        ).fetchone()
        self._intent: Intent | None = None if row is None else Intent(*row)

    def maintain(self) -> None:
        """Checkpoint the WAL into the database (PASSIVE: never blocks); call in idle time."""
        self._db.execute("PRAGMA wal_checkpoint(PASSIVE)")

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, Any]:
        """The run's stored settings (JSON values)."""
        rows = self._db.execute("SELECT key, value FROM meta").fetchall()
        return {k: json.loads(v) for k, v in rows}

    def set_meta(self, values: Mapping[str, Any]) -> None:
        with self._transaction():
            for k, v in values.items():
                self._db.execute(
                    "INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (k, json.dumps(v))
                )

    def run_id(self) -> str:
        """This run's id (random, created with the log): part of the robot's idempotency key."""
        row = self._db.execute("SELECT value FROM meta WHERE key = 'run'").fetchone()
        if row is not None:
            value: str = json.loads(row[0])
            return value
        run = secrets.token_hex(8)
        self._db.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('run', ?)", (json.dumps(run),)
        )
        return self.run_id()

    # ------------------------------------------------------------------ steps
    def begin_step(
        self, step: int, episode: int, s: int, a: int, *, boot: str = "", robot_episode: int = 0
    ) -> None:
        """Commit the intent of interaction ``step``: action ``a`` in state ``s``.

        ``boot`` / ``robot_episode``: the robot process and episode that reported ``s``.
        """
        if step != self._next:
            raise ValueError(f"step {step} is not the next step of the log (expected {self._next})")
        if self._intent is not None:
            raise ValueError("the log already has an unfinished step; complete or void it first")
        self._db.execute(
            "INSERT INTO steps(step, episode, s, a, boot, robot_episode, t_sent) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (int(step), int(episode), int(s), int(a), str(boot), int(robot_episode), time.time()),
        )
        self._intent = Intent(
            int(step), int(episode), int(s), int(a), str(boot), int(robot_episode)
        )
        self._next = int(step) + 1

    def complete_step(
        self, step: int, r: float, s2: int, terminated: bool, truncated: bool
    ) -> None:
        """Commit the outcome of interaction ``step`` (which must be the open intent)."""
        cur = self._db.execute(
            "UPDATE steps SET r = ?, s2 = ?, terminated = ?, truncated = ?, t_observed = ? "
            "WHERE step = ? AND r IS NULL",
            (
                float(r),
                int(s2),
                int(bool(terminated)),
                int(bool(truncated)),
                time.time(),
                int(step),
            ),
        )
        if cur.rowcount != 1:
            raise ValueError(f"step {step} is not an open intent of the log")
        self._intent = None

    def void_step(self, step: int, reason: str) -> None:
        """Delete the open intent ``step`` (its action never ran) and record why."""
        with self._transaction():
            cur = self._db.execute("DELETE FROM steps WHERE step = ? AND r IS NULL", (int(step),))
            if cur.rowcount != 1:
                raise ValueError(f"step {step} is not an open intent of the log")
            self._event("void", step, reason)
        self._refresh()
        for ckpt in self.checkpoints():
            if ckpt.step >= step:  # it acted for the voided step; drop it, older ones remain
                self._drop_checkpoint(ckpt)

    def intent(self) -> Intent | None:
        """The open intent (an action sent or about to be sent, outcome not logged)."""
        return self._intent

    def next_step(self) -> int:
        """The step index the next interaction gets."""
        return self._next

    def count(self) -> int:
        """Number of completed interactions."""
        return int(self._db.execute("SELECT COUNT(*) FROM steps WHERE r IS NOT NULL").fetchone()[0])

    def last_completed(self) -> Experience | None:
        rows = list(self.experiences(self._last_completed_step()))
        return rows[-1] if rows else None

    def _last_completed_step(self) -> int:
        row = self._db.execute("SELECT MAX(step) FROM steps WHERE r IS NOT NULL").fetchone()
        return 0 if row[0] is None else int(row[0])

    def experiences(self, from_step: int = 0) -> Iterator[Experience]:
        """Completed interactions with ``step >= from_step``, in order."""
        cur = self._db.execute(
            "SELECT step, episode, s, a, r, s2, terminated, truncated, boot, robot_episode "
            "FROM steps WHERE step >= ? AND r IS NOT NULL ORDER BY step",
            (int(from_step),),
        )
        for step, episode, s, a, r, s2, term, trunc, boot, r_ep in cur:
            yield Experience(step, episode, s, a, float(r), s2, bool(term), bool(trunc), boot, r_ep)

    def arrays(
        self, from_step: int = 0
    ) -> tuple[IntArray, IntArray, FloatArray, IntArray, BoolArray]:
        """``(s, a, r, s2, terminated)`` arrays of completed interactions from ``from_step``."""
        rows = self._db.execute(
            "SELECT s, a, r, s2, terminated FROM steps WHERE step >= ? AND r IS NOT NULL "
            "ORDER BY step",
            (int(from_step),),
        ).fetchall()
        arr = np.array(rows, dtype=np.float64).reshape(-1, 5)
        return (
            arr[:, 0].astype(np.int64),
            arr[:, 1].astype(np.int64),
            arr[:, 2].copy(),
            arr[:, 3].astype(np.int64),
            arr[:, 4].astype(bool),
        )

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, agent: Any, step: int, *, acted: bool) -> Checkpoint:
        """Save ``agent`` (which includes the interactions ``< step``) atomically.

        ``acted`` says whether the agent already chose the action of ``step``.

        The files are written into a temporary directory that is renamed into place
        (atomic on POSIX) before the checkpoint row is committed, so a crash at any
        moment leaves either no checkpoint or a complete one. Like the log's commits,
        the files are fsynced only with ``synchronous="FULL"``; with NORMAL they
        survive a crash of the process, not of the OS (an fsync can take longer
        than a time-scaled action on a busy disk).
        """
        self.checkpoint_dir.mkdir(exist_ok=True)
        final = self.checkpoint_dir / f"step-{int(step):08d}"
        tmp = self.checkpoint_dir / f".tmp-{int(step):08d}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        agent.save(tmp / "agent.npz")
        durable = self.synchronous == "FULL"  # NORMAL: process-crash safety needs no fsync
        if durable:
            for child in tmp.iterdir():
                with open(child, "rb") as fh:
                    os.fsync(fh.fileno())
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        if durable:
            fd = os.open(self.checkpoint_dir, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        self._db.execute(
            "INSERT OR REPLACE INTO checkpoints(step, path, updates, acted, created) "
            "VALUES (?, ?, ?, ?, ?)",
            (int(step), final.name, int(agent.updates), int(bool(acted)), time.time()),
        )
        return Checkpoint(int(step), final / "agent.npz", int(agent.updates), bool(acted))

    def checkpoints(self) -> list[Checkpoint]:
        rows = self._db.execute(
            "SELECT step, path, updates, acted FROM checkpoints ORDER BY step"
        ).fetchall()
        return [
            Checkpoint(int(s), self.checkpoint_dir / p / "agent.npz", int(u), bool(a))
            for s, p, u, a in rows
        ]

    def latest_checkpoint(self) -> Checkpoint | None:
        """The newest checkpoint whose files exist (None if there is none)."""
        for ckpt in reversed(self.checkpoints()):
            if ckpt.path.parent.is_dir() and any(ckpt.path.parent.iterdir()):
                return ckpt
        return None

    def prune_checkpoints(self, keep: int = 2) -> None:
        """Delete all but the newest ``keep`` checkpoints (and stray temporary dirs)."""
        ckpts = self.checkpoints()
        for ckpt in ckpts[: max(0, len(ckpts) - keep)]:
            self._drop_checkpoint(ckpt)
        if self.checkpoint_dir.is_dir():
            for child in self.checkpoint_dir.glob(".tmp-*"):
                shutil.rmtree(child, ignore_errors=True)

    def _drop_checkpoint(self, ckpt: Checkpoint) -> None:
        self._db.execute("DELETE FROM checkpoints WHERE step = ?", (ckpt.step,))
        shutil.rmtree(ckpt.path.parent, ignore_errors=True)

    # ------------------------------------------------------------------ events
    def _event(self, kind: str, step: int | None, detail: str) -> None:
        self._db.execute(
            "INSERT INTO events(t, step, kind, detail) VALUES (?, ?, ?, ?)",
            (time.time(), step, kind, detail),
        )

    def event(self, kind: str, step: int | None, detail: str) -> None:
        """Record a notable event (robot restart, resume, error) in the log."""
        self._event(kind, step, detail)

    def events(self) -> list[tuple[int | None, str, str]]:
        return [
            (s, k, d)
            for s, k, d in self._db.execute(
                "SELECT step, kind, detail FROM events ORDER BY id"
            ).fetchall()
        ]

    # ------------------------------------------------------------------ plumbing
    class _Tx:
        def __init__(self, db: sqlite3.Connection) -> None:
            self.db = db

        def __enter__(self) -> None:
            self.db.execute("BEGIN IMMEDIATE")

        def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
            self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")

    def _transaction(self) -> ExperienceLog._Tx:
        return ExperienceLog._Tx(self._db)

    def close(self) -> None:
        try:
            self._db.execute("PRAGMA wal_checkpoint(PASSIVE)")
        finally:
            self._db.close()

    def __enter__(self) -> ExperienceLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
