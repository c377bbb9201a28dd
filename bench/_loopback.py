"""What the real-time benches share: a free loopback port, the log's interaction count."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from qorl.realtime.sim_process import free_loopback_address


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    return int(free_loopback_address().rsplit(":", 1)[1])


def logged_interactions(log: Path) -> int:
    """Completed interactions in the experience log under ``log`` (0 if unreadable)."""
    db = log / "experience.sqlite"
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM steps WHERE r IS NOT NULL").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0
