"""What the real-time benches share: a free loopback port (``free_port``), the log's
interaction count."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from qorl.realtime.sim_process import free_loopback_port

free_port = free_loopback_port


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
