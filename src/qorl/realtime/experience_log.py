"""The durable experience log: every real interaction in an embedded SQLite database.

Real experience is the expensive resource (0.4 s of robot time each), so it is
written down before anything else happens with it. One log directory holds one run:

    DIR/experience.sqlite     the log (WAL mode; with DIR/experience.sqlite-wal and -shm)
    DIR/run.json              the run's id: the directory remembers that a run lives here
    DIR/checkpoints/step-N/   agent checkpoints (``agent.save``), N = first step not included
    DIR/metrics.jsonl         per-step timing metrics (best effort, not durable; rotated)
    DIR/learner.lock          held (``flock``) by the one process that has the log open

One process writes a log at a time (the learner): opening takes an exclusive
``flock`` on ``DIR/learner.lock`` for as long as the log is open (the kernel releases
it when the process ends, however it ends), so a second learner is refused at once,
told the pid, host and start time of the holder. The next step and the open intent
are cached in memory so the commits on the decision path are single statements.

A log folder is untrusted input (it may have been altered, or come from elsewhere).
SQLite runs with ``trusted_schema=OFF`` (no SQL functions or virtual tables run from
the schema) and, where Python offers ``Connection.setconfig`` (3.12+), in defensive
mode; a schema object qorl never makes (a trigger, a view, an index, another table,
another column) is refused before anything is written. Paths are derived, never read:
checkpoint ``N`` lives in ``checkpoints/step-N`` and a row naming anything else is
refused, as is a ``checkpoints`` folder that is a link. The rows are checked as the
live path checks what a robot reports: steps contiguous from 0, at most one open
intent (the newest row), rewards finite within the robot's bound
(:data:`~qorl.realtime.protocol.MAX_ROBOT_REWARD`), states and actions inside the
run's spaces, voids and checkpoints within the steps the log reached.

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
the step index is reused, keeping the completed rows contiguous. A voided intent is
kept in ``voids``: the agent chose that action (its exploration counters and step
counter saw it), so a replay of the log records it too, and the agent after any
resume equals a replay of the log.

Durability: WAL with ``synchronous=NORMAL`` (default) makes every commit survive a
crash of the *process* (``kill -9``): the WAL frames are in the OS page cache before
``COMMIT`` returns. Only an OS crash or power loss can lose the last commits; use
``synchronous="FULL"`` (an fsync per commit, ~ms on ordinary disks, on the decision
path) when that matters more than latency.

Faults: every SQLite or OS error (corrupt file, read-only file or folder, full disk)
becomes an :class:`ExperienceLogError` naming the file and the cause. Opening checks
the database's integrity (``PRAGMA quick_check``) and its history: a database that
holds no run, or another run, in a directory where a run was (``run.json``,
checkpoints, metrics) is refused, never silently started afresh.
"""

from __future__ import annotations

import errno
import fcntl
import functools
import hashlib
import json
import os
import secrets
import shutil
import socket
import sqlite3
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import numpy as np

from qorl._types import BoolArray, FloatArray, IntArray
from qorl.realtime.protocol import MAX_ROBOT_REWARD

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
    created REAL NOT NULL,
    voids INTEGER NOT NULL DEFAULT 0,
    sha256 TEXT
);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    step INTEGER,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS voids (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    step INTEGER NOT NULL,
    s INTEGER NOT NULL,
    a INTEGER NOT NULL,
    t REAL NOT NULL
);
"""
#: Tables of a qorl experience log (a database with other tables only is foreign).
_TABLES = ("meta", "steps", "checkpoints", "events", "voids")
#: Columns added to ``checkpoints`` after the first release of the log format.
_CHECKPOINT_COLUMNS = {"voids": "INTEGER NOT NULL DEFAULT 0", "sha256": "TEXT"}
#: The columns of each table (``checkpoints`` of older logs lack the added ones).
_COLUMNS = {
    "meta": ("key", "value"),
    "steps": (
        "step", "episode", "s", "a", "r", "s2", "terminated", "truncated", "boot",
        "robot_episode", "t_sent", "t_observed",
    ),
    "checkpoints": ("step", "path", "updates", "acted", "created", *_CHECKPOINT_COLUMNS),
    "events": ("id", "t", "step", "kind", "detail"),
    "voids": ("id", "step", "s", "a", "t"),
}  # fmt: skip
#: The lock file of the log's one writer.
LOCK_FILE = "learner.lock"

SYNCHRONOUS_MODES = ("NORMAL", "FULL")
#: SQLite page cache of the log's connection (KiB).
_CACHE_KIB = 256

_P = ParamSpec("_P")
_R = TypeVar("_R")


class ExperienceLogError(ValueError):
    """The experience log cannot be used: the message names the file and the cause."""


def _cause(exc: BaseException) -> str:
    """A short human reason for an SQLite or OS error, with what to do about it."""
    if isinstance(exc, OSError):
        if exc.errno == errno.ENOSPC or exc.errno == errno.EFBIG:
            return f"{exc.strerror or exc}: the disk is full; free space, then --resume"
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            return f"{exc.strerror or exc}: choose a writable --log folder"
        return str(exc.strerror or exc)
    text = str(exc) or type(exc).__name__
    low = text.lower()
    if "disk is full" in low:
        return f"{text}: free space on the disk, then --resume (nothing committed is lost)"
    if "readonly" in low or "read-only" in low:
        return f"{text}: the file or its folder is read-only; choose a writable --log"
    if "malformed" in low or "not a database" in low or "corrupt" in low:
        return f"{text}: the file is damaged; restore it from a backup or use another --log"
    if "unable to open" in low:
        return f"{text}: the folder cannot be written or does not exist"
    if "disk i/o error" in low:
        return f"{text}: the disk failed or is full"
    return text


def _guarded(method: Callable[_P, _R]) -> Callable[_P, _R]:
    """Turn SQLite and OS errors raised inside a method into ExperienceLogError."""

    @functools.wraps(method)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return method(*args, **kwargs)
        except (sqlite3.Error, OSError) as exc:
            log = args[0]
            where = getattr(log, "path", "the experience log")
            if isinstance(exc, OSError) and exc.filename is not None:
                where = exc.filename
            raise ExperienceLogError(f"experience log {str(where)!r}: {_cause(exc)}") from None

    return wrapper


@dataclass(frozen=True)
class _Choice:
    """Action ``a`` chosen in state ``s`` as interaction ``step`` of the learner's
    ``episode``."""

    step: int
    episode: int
    s: int
    a: int


@dataclass(frozen=True)
class Experience(_Choice):
    """One completed interaction ``(s, a, r, s2)`` of the log (``episode``: the learner's)."""

    r: float
    s2: int
    terminated: bool
    truncated: bool
    boot: str = ""
    robot_episode: int = 0


@dataclass(frozen=True)
class Intent(_Choice):
    """An action that was (maybe) sent but whose outcome is not in the log yet.

    ``boot`` and ``robot_episode`` identify the robot process and its episode in which
    ``s`` was observed.
    """

    boot: str = ""
    robot_episode: int = 0


@dataclass(frozen=True)
class Void:
    """A voided intent: action ``a`` chosen in state ``s`` for ``step``, never an
    experience (``id`` orders the voids of the run)."""

    id: int
    step: int
    s: int
    a: int


@dataclass(frozen=True)
class Checkpoint:
    """An agent checkpoint that includes exactly the interactions ``< step``.

    ``acted``: the agent had also already chosen (``act``) the action of ``step``.
    ``voids``: how many voided intents of the log it includes. ``sha256``: the
    checksum of the agent file (None for checkpoints written before it was kept).
    """

    step: int
    path: Path
    updates: int
    acted: bool
    voids: int = 0
    sha256: str | None = None


def _lock_holder(fd: int) -> str:
    """Who holds a log's lock, from its lock file: ``pid P on host H since T``."""
    try:
        info = json.loads(os.pread(fd, 4096, 0))
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(info["started"])))
        return f"pid {int(info['pid'])} on host {str(info['host'])[:64]} since {since}"
    except (OSError, ValueError, TypeError, KeyError, OverflowError):
        return "a process that did not say who it is"


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's content, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
        self.path = self.directory / "experience.sqlite"
        self.checkpoint_dir = self.directory / "checkpoints"
        self.synchronous = mode
        if self.directory.exists() and not self.directory.is_dir():
            raise ValueError(f"log directory {str(self.directory)!r} is not a directory")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ExperienceLogError(
                f"cannot create the log directory {str(self.directory)!r}: {_cause(exc)}"
            ) from None
        if not os.access(self.directory, os.W_OK):
            raise ExperienceLogError(
                f"log directory {str(self.directory)!r} is read-only (a read-only mount, or "
                "no write permission); SQLite needs to write next to the log even to read it: "
                "copy the folder somewhere writable, or choose another --log"
            )
        self._lock_fd = self._lock()
        try:
            self._db = self._open(mode)
        except BaseException:
            self._unlock()
            raise
        try:
            self._check_rows()
            self._check_history()
            self._refresh()
        except BaseException:
            self._db.close()
            self._unlock()
            raise

    # ------------------------------------------------------------------ one writer
    def _lock(self) -> int:
        """Take the log's writer lock (``flock`` on ``DIR/learner.lock``), or refuse at
        once naming its holder; the file then names this process."""
        path = self.directory / LOCK_FILE
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise ExperienceLogError(f"cannot open {str(path)!r}: {_cause(exc)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _lock_holder(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise ExperienceLogError(
                    f"log folder {str(self.directory)!r} is in use by another learner "
                    f"({holder}): one learner writes a log at a time; stop that one, or "
                    "choose another --log"
                ) from None
            raise ExperienceLogError(
                f"cannot lock {str(path)!r} ({exc.strerror}): the log needs a file system "
                "with flock (not every network file system has it)"
            ) from None
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        try:  # best effort: the lock holds without it (a full disk may refuse the bytes)
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        except OSError:
            pass
        return fd

    def _unlock(self) -> None:
        if self._lock_fd >= 0:
            os.close(self._lock_fd)  # releases the flock
            self._lock_fd = -1

    @_guarded
    def _open(self, mode: str) -> sqlite3.Connection:
        """Connect, check the file's integrity and kind, set WAL; create the schema."""
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        try:
            db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        except (sqlite3.Error, OSError) as exc:
            raise ExperienceLogError(f"experience log {str(self.path)!r}: {_cause(exc)}") from None
        try:
            # nothing in the file may run code or rewrite what is stored: no SQL functions
            # from the schema, no writes to sqlite_master (defensive, Python 3.12+)
            db.execute("PRAGMA trusted_schema=OFF")
            defensive = getattr(sqlite3, "SQLITE_DBCONFIG_DEFENSIVE", None)
            if defensive is not None and hasattr(db, "setconfig"):
                db.setconfig(defensive, True)
            if not fresh:
                self._check_schema(db)
                problems = [
                    " ".join(str(row[0]).split()) for row in db.execute("PRAGMA quick_check(3)")
                ]
                if problems != ["ok"]:
                    raise ExperienceLogError(
                        f"{str(self.path)!r} is not a usable experience log: the integrity "
                        f"check failed ({'; '.join(problems)}); restore it from a backup or "
                        "use another --log"
                    )
            journal = db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(journal).lower() != "wal":
                raise ExperienceLogError(
                    f"{str(self.path)!r}: cannot enable WAL mode (got {journal!r})"
                )
            db.execute(f"PRAGMA synchronous={mode}")
            # The log appends at the right edge of its B-trees: a few hot pages. A small
            # page cache (SQLite's default is 2 MiB) keeps the learner's memory flat
            # instead of growing with the log until the default is full.
            db.execute(f"PRAGMA cache_size=-{_CACHE_KIB}")
            # WAL checkpoints (copying the WAL into the database, with fsyncs) would run
            # inside some commit on the decision path; the learner calls maintain() in
            # its idle time instead.
            db.execute("PRAGMA wal_autocheckpoint=0")
            db.executescript(_SCHEMA)
            columns = {row[1] for row in db.execute("PRAGMA table_info(checkpoints)")}
            for name, kind in _CHECKPOINT_COLUMNS.items():
                if name not in columns:
                    db.execute(f"ALTER TABLE checkpoints ADD COLUMN {name} {kind}")
        except ExperienceLogError:
            db.close()
            raise
        except (sqlite3.Error, OSError) as exc:
            db.close()
            if isinstance(exc, sqlite3.DatabaseError) and not isinstance(
                exc, sqlite3.OperationalError
            ):
                raise ExperienceLogError(
                    f"{str(self.path)!r} is not a usable experience log: {_cause(exc)}"
                ) from None
            raise ExperienceLogError(f"experience log {str(self.path)!r}: {_cause(exc)}") from None
        return db

    def _refuse(self, what: str) -> ExperienceLogError:
        return ExperienceLogError(
            f"{str(self.path)!r} is not a usable experience log: {what}; the log was altered "
            "or damaged: restore its folder from a backup, or use another --log"
        )

    def _check_schema(self, db: sqlite3.Connection) -> None:
        """Refuse a database holding anything a qorl log does not (see module docstring)."""
        objects = db.execute("SELECT type, name, tbl_name FROM sqlite_master").fetchall()
        tables = {name for kind, name, _ in objects if kind == "table"}
        if tables and "steps" not in tables:
            found = ", ".join(sorted(t for t in tables if not t.startswith("sqlite_")))
            raise ExperienceLogError(
                f"{str(self.path)!r} is not a usable experience log: it is another "
                f"SQLite database (tables: {found}); choose another --log"
            )
        for kind, name, table in objects:
            if kind == "table" and (name in _TABLES or name == "sqlite_sequence"):
                continue
            if kind == "index" and name.startswith("sqlite_autoindex_") and table in _TABLES:
                continue  # the index of a PRIMARY KEY / UNIQUE constraint
            raise self._refuse(
                f"it holds an unexpected {kind} {name!r} (a qorl log holds only the tables "
                f"{', '.join(_TABLES)})"
            )
        for table in sorted(tables & set(_TABLES)):
            columns = [str(row[1]) for row in db.execute(f"PRAGMA table_xinfo({table})")]
            expected = list(_COLUMNS[table])
            if table == "checkpoints":  # older logs lack the columns added since
                expected = expected[: max(5, len(columns))]
            if columns != expected:
                raise self._refuse(
                    f"its table {table} has the columns {', '.join(columns)}, not "
                    f"{', '.join(expected)}"
                )

    @_guarded
    def _check_rows(self) -> None:
        """Check the rows as the live path checks a robot's reports (module docstring)."""
        if self.checkpoint_dir.is_symlink():
            raise self._refuse(
                f"its checkpoints folder {str(self.checkpoint_dir)!r} is a link (checkpoints "
                "live inside the log folder)"
            )
        db = self._db
        count, first, last = db.execute(
            "SELECT COUNT(*), MIN(step), MAX(step) FROM steps"
        ).fetchone()
        if count and (first != 0 or last - first + 1 != count):
            gap = db.execute(
                "SELECT MIN(step) + 1 FROM steps AS s WHERE NOT EXISTS "
                "(SELECT 1 FROM steps AS t WHERE t.step = s.step + 1) AND step < ?",
                (last,),
            ).fetchone()[0]
            missing = 0 if first != 0 else gap
            raise self._refuse(
                f"its steps are not contiguous from 0: step {missing} is missing ({count} rows "
                f"for steps {first}..{last})"
            )
        open_rows = db.execute(
            "SELECT step FROM steps WHERE r IS NULL OR s2 IS NULL OR terminated IS NULL "
            "OR truncated IS NULL ORDER BY step"
        ).fetchall()
        if open_rows and (len(open_rows) > 1 or open_rows[0][0] != last):
            raise self._refuse(
                f"step {open_rows[0][0]} is an open intent but not the newest row (step {last})"
            )
        bad = db.execute(
            "SELECT step, r FROM steps WHERE r IS NOT NULL AND "
            "(typeof(r) NOT IN ('real', 'integer') OR abs(r) > ?) LIMIT 1",
            (MAX_ROBOT_REWARD,),
        ).fetchone()
        if bad is not None:
            raise self._refuse(
                f"step {bad[0]} has the reward {bad[1]!r}, outside the robot's bound "
                f"[-{MAX_ROBOT_REWARD:g}, {MAX_ROBOT_REWARD:g}]"
            )
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
        try:
            n_obs = int(json.loads(meta.get("n_observations", "null")) or 0) or None
            n_act = int(json.loads(meta.get("n_actions", "null")) or 0) or None
        except (ValueError, TypeError):
            raise self._refuse(
                "its stored sizes n_observations / n_actions are not numbers"
            ) from None
        inside = "typeof({c}) = 'integer' AND {c} >= 0 AND ({n} IS NULL OR {c} < {n})"
        states = f"{inside.format(c='s', n=':n_obs')} AND {inside.format(c='a', n=':n_act')}"
        flags = "typeof({c}) = 'integer' AND {c} IN (0, 1)"
        outcome = (
            f"r IS NULL OR ({inside.format(c='s2', n=':n_obs')} AND "
            f"{flags.format(c='terminated')} AND {flags.format(c='truncated')})"
        )
        sizes = {"n_obs": n_obs, "n_act": n_act}
        bad = db.execute(
            f"SELECT step FROM steps WHERE NOT ({states} AND ({outcome}) AND "
            "typeof(episode) = 'integer' AND episode >= 0) LIMIT 1",
            sizes,
        ).fetchone()
        if bad is not None:
            raise self._refuse(
                f"step {bad[0]} holds a state, action or flag outside the run's spaces "
                f"({n_obs} observations, {n_act} actions)"
            )
        reach = 0 if last is None else last + 1
        bad = db.execute(
            f"SELECT id, step FROM voids WHERE NOT ({states} AND typeof(step) = 'integer' "
            "AND step >= 0 AND step <= :reach) LIMIT 1",
            {**sizes, "reach": reach},
        ).fetchone()
        if bad is not None:
            raise self._refuse(
                f"void {bad[0]} (step {bad[1]!r}) is not a choice of a step the log reached "
                f"(0..{reach}) inside the run's spaces"
            )
        rows = db.execute("SELECT step, path FROM checkpoints").fetchall()
        for step, name in rows:
            if not isinstance(step, int) or not 0 <= step <= reach:
                raise self._refuse(f"a checkpoint row names step {step!r}, outside 0..{reach}")
            self._checkpoint_folder(step, name)

    def _checkpoint_folder(self, step: int, name: object) -> Path:
        """``checkpoints/step-N`` of checkpoint ``step``; a row naming anything else is
        refused (a crafted row could otherwise have a folder outside the log deleted)."""
        expected = f"step-{int(step):08d}"
        if name != expected:
            raise self._refuse(
                f"the checkpoint row of step {step} names {name!r}, not {expected!r}: a "
                "folder outside the log's checkpoints folder is never used"
            )
        return self.checkpoint_dir / expected

    # ------------------------------------------------------------------ history
    @property
    def run_file(self) -> Path:
        """``DIR/run.json``: the id of the run that lives in this directory."""
        return self.directory / "run.json"

    def _traces(self) -> list[str]:
        """What in the directory shows that a run lived here (besides the database)."""
        found = []
        if self.run_file.exists():
            found.append("run.json")
        if self.checkpoint_dir.is_dir():
            steps = sorted(p.name for p in self.checkpoint_dir.glob("step-*"))
            if steps:
                found.append(f"{len(steps)} checkpoints (up to {steps[-1]})")
        metrics = self.directory / "metrics.jsonl"
        if metrics.exists() and metrics.stat().st_size > 0:
            found.append("metrics.jsonl")
        return found

    def _recorded_run(self) -> str | None:
        """The run id in ``run.json`` (None if there is no such file)."""
        try:
            text = self.run_file.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        try:
            run = json.loads(text)["run"]
        except (ValueError, KeyError, TypeError):
            raise ExperienceLogError(
                f"{str(self.run_file)!r} is damaged ({text[:40]!r}); it names the run that "
                "lives in this directory"
            ) from None
        return str(run)

    @_guarded
    def _check_history(self) -> None:
        """Refuse a database that does not hold the run this directory remembers."""
        row = self._db.execute("SELECT value FROM meta WHERE key = 'run'").fetchone()
        stored = None if row is None else str(json.loads(row[0]))
        has_rows = self._db.execute("SELECT 1 FROM steps LIMIT 1").fetchone() is not None
        has_meta = self._db.execute("SELECT 1 FROM meta LIMIT 1").fetchone() is not None
        recorded = self._recorded_run()
        if stored is None and not has_rows and not has_meta:
            traces = self._traces()
            if traces:
                raise ExperienceLogError(
                    f"{str(self.path)!r} holds no run, but {str(self.directory)!r} is the "
                    f"folder of one ({', '.join(traces)}): the log was emptied, truncated or "
                    "replaced. Restore experience.sqlite (with its -wal file) from a backup, "
                    "or choose another --log"
                )
            return
        if recorded is not None and stored is not None and recorded != stored:
            raise ExperienceLogError(
                f"{str(self.path)!r} holds run {stored}, but {str(self.directory)!r} is the "
                f"folder of run {recorded} (run.json): the database was replaced by another "
                "run's. Restore this run's experience.sqlite, or choose another --log"
            )
        if stored is not None and recorded is None:
            self._write_run_file(stored)

    def _write_run_file(self, run: str) -> None:
        tmp = self.run_file.with_name(f".run.json.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"run": run, "log": self.path.name}) + "\n", encoding="utf-8")
        os.replace(tmp, self.run_file)

    @_guarded
    def _refresh(self) -> None:
        """Re-read the next step and open intent (cached: one writer per log)."""
        row = self._db.execute("SELECT MAX(step) FROM steps").fetchone()
        self._next = 0 if row[0] is None else int(row[0]) + 1
        row = self._db.execute(
            "SELECT step, episode, s, a, boot, robot_episode FROM steps WHERE r IS NULL "
            "ORDER BY step DESC LIMIT 1"
        ).fetchone()
        self._intent: Intent | None = None if row is None else Intent(*row)

    @_guarded
    def maintain(self) -> None:
        """Checkpoint the WAL into the database (PASSIVE: never blocks); call in idle time."""
        self._db.execute("PRAGMA wal_checkpoint(PASSIVE)")

    # ------------------------------------------------------------------ meta
    @_guarded
    def meta(self) -> dict[str, Any]:
        """The run's stored settings (JSON values)."""
        rows = self._db.execute("SELECT key, value FROM meta").fetchall()
        return {k: json.loads(v) for k, v in rows}

    @_guarded
    def set_meta(self, values: Mapping[str, Any]) -> None:
        with self._transaction():
            for k, v in values.items():
                self._db.execute(
                    "INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (k, json.dumps(v))
                )

    @_guarded
    def run_id(self) -> str:
        """This run's id (random, created with the log): part of the robot's idempotency
        key. Creating it also writes ``run.json``, so the directory remembers the run."""
        row = self._db.execute("SELECT value FROM meta WHERE key = 'run'").fetchone()
        if row is not None:
            value: str = json.loads(row[0])
            return value
        run = secrets.token_hex(8)
        self._db.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('run', ?)", (json.dumps(run),)
        )
        value = self.run_id()
        self._write_run_file(value)
        return value

    # ------------------------------------------------------------------ steps
    @_guarded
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

    @_guarded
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

    @_guarded
    def void_step(self, step: int, reason: str) -> None:
        """Delete the open intent ``step`` (its outcome was never reported, so it is not
        an experience), keep it in ``voids`` (the agent did choose it) and record why.

        Checkpoints that acted for the voided step are dropped in the same transaction
        (older ones remain), so every checkpoint left is one a replay can continue."""
        dropped = [c for c in self.checkpoints() if c.step >= step]
        with self._transaction():
            row = self._db.execute(
                "SELECT s, a FROM steps WHERE step = ? AND r IS NULL", (int(step),)
            ).fetchone()
            if row is None:
                raise ValueError(f"step {step} is not an open intent of the log")
            self._db.execute("DELETE FROM steps WHERE step = ?", (int(step),))
            self._db.execute(
                "INSERT INTO voids(step, s, a, t) VALUES (?, ?, ?, ?)",
                (int(step), int(row[0]), int(row[1]), time.time()),
            )
            self._event("void", step, reason)
            for ckpt in dropped:
                self._db.execute("DELETE FROM checkpoints WHERE step = ?", (ckpt.step,))
        self._refresh()
        for ckpt in dropped:
            shutil.rmtree(ckpt.path.parent, ignore_errors=True)

    @_guarded
    def voids(self, after: int = 0) -> list[Void]:
        """The voided intents with ``id > after``, in the order they were voided."""
        rows = self._db.execute(
            "SELECT id, step, s, a FROM voids WHERE id > ? ORDER BY id", (int(after),)
        ).fetchall()
        return [Void(int(i), int(k), int(s_), int(a)) for i, k, s_, a in rows]

    @_guarded
    def void_count(self) -> int:
        """Number of voided intents so far (the id of the newest one)."""
        row = self._db.execute("SELECT MAX(id) FROM voids").fetchone()
        return 0 if row[0] is None else int(row[0])

    def intent(self) -> Intent | None:
        """The open intent (an action sent or about to be sent, outcome not logged)."""
        return self._intent

    def next_step(self) -> int:
        """The step index the next interaction gets."""
        return self._next

    @_guarded
    def count(self) -> int:
        """Number of completed interactions."""
        return int(self._db.execute("SELECT COUNT(*) FROM steps WHERE r IS NOT NULL").fetchone()[0])

    @_guarded
    def last_completed(self) -> Experience | None:
        rows = list(self.experiences(self._last_completed_step()))
        return rows[-1] if rows else None

    def _last_completed_step(self) -> int:
        row = self._db.execute("SELECT MAX(step) FROM steps WHERE r IS NOT NULL").fetchone()
        return 0 if row[0] is None else int(row[0])

    def experiences(self, from_step: int = 0) -> Iterator[Experience]:
        """Completed interactions with ``step >= from_step``, in order."""
        try:
            cur = self._db.execute(
                "SELECT step, episode, s, a, r, s2, terminated, truncated, boot, robot_episode "
                "FROM steps WHERE step >= ? AND r IS NOT NULL ORDER BY step",
                (int(from_step),),
            )
            for step, episode, s, a, r, s2, term, trunc, boot, r_ep in cur:
                yield Experience(
                    step, episode, s, a, float(r), s2, bool(term), bool(trunc), boot, r_ep
                )
        except sqlite3.Error as exc:
            raise ExperienceLogError(f"experience log {str(self.path)!r}: {_cause(exc)}") from None

    @_guarded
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

    def step_times(self, from_step: int = 0) -> Iterator[tuple[int, float, float]]:
        """``(step, t_sent, t_observed)`` of completed interactions from ``from_step``, in
        order: the learner's wall clock (``time.time()``) when the intent and the
        outcome were committed."""
        try:
            cur = self._db.execute(
                "SELECT step, t_sent, COALESCE(t_observed, t_sent) FROM steps "
                "WHERE step >= ? AND r IS NOT NULL ORDER BY step",
                (int(from_step),),
            )
            for step, t_sent, t_observed in cur:
                yield int(step), float(t_sent), float(t_observed)
        except sqlite3.Error as exc:
            raise ExperienceLogError(f"experience log {str(self.path)!r}: {_cause(exc)}") from None

    # ------------------------------------------------------------------ checkpoints
    @_guarded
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
        digest = file_sha256(final / "agent.npz")
        voids = self.void_count()
        self._db.execute(
            "INSERT OR REPLACE INTO checkpoints(step, path, updates, acted, created, voids, "
            "sha256) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                int(step),
                final.name,
                int(agent.updates),
                int(bool(acted)),
                time.time(),
                voids,
                digest,
            ),
        )
        return Checkpoint(
            int(step), final / "agent.npz", int(agent.updates), bool(acted), voids, digest
        )

    @_guarded
    def checkpoints(self) -> list[Checkpoint]:
        rows = self._db.execute(
            "SELECT step, path, updates, acted, voids, sha256 FROM checkpoints ORDER BY step"
        ).fetchall()
        return [
            Checkpoint(
                int(s), self._checkpoint_folder(s, p) / "agent.npz", int(u), bool(a), int(v), h
            )
            for s, p, u, a, v, h in rows
        ]

    @_guarded
    def latest_checkpoint(self) -> Checkpoint | None:
        """The newest checkpoint whose files exist (None if there is none)."""
        for ckpt in reversed(self.checkpoints()):
            if ckpt.path.parent.is_dir() and any(ckpt.path.parent.iterdir()):
                return ckpt
        return None

    @_guarded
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

    @_guarded
    def event(self, kind: str, step: int | None, detail: str) -> None:
        """Record a notable event (robot restart, resume, error) in the log."""
        self._event(kind, step, detail)

    @_guarded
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
        """Checkpoint the WAL (best effort: a full disk or a damaged file must not hide
        the error that ended the run) and close the database."""
        try:
            self._db.execute("PRAGMA wal_checkpoint(PASSIVE)")
        except sqlite3.Error:
            pass
        finally:
            self._db.close()
            self._unlock()

    def __enter__(self) -> ExperienceLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
