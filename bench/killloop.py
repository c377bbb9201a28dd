"""Kill loop: SIGKILL the learner (and now and then the robot) at random moments of a
real-time run, resume each time, and check that nothing was lost, duplicated or
corrupted.

Usage::

    .venv/bin/python bench/killloop.py [--kills 50] [--interactions 2000] [--robot-kills 6]
                                       [--time-scale 8] [--seed 0]

``qorl robot serve-sim`` (CupFinder, 0.4 s per action / ``--time-scale``, with
``--trace``: the robot's own record of every action it executed) and ``qorl learn``
run as separate processes on loopback. The learner is started (then ``--resume``d) and
killed with SIGKILL after a random time (uniform over 0.5 .. 6 s, so kills land during
start-up, warm-up, resume and the loop alike), until it has been killed ``--kills``
times; ``--robot-kills`` of those rounds also SIGKILL the robot and start a new robot
process on the same address (a new boot). A last ``--resume`` runs the log to
``--interactions``. Then it checks:

1. SQLite's ``PRAGMA integrity_check`` of the log is ``ok``;
2. the steps are 0..N-1, each once, and chained (within an episode each step starts
   where the previous one ended);
3. for every robot process, the log's rows of that boot are exactly what the robot
   traced, except that a killed robot's last traced action may be missing (executed
   but never reported: the learner voided it), so nothing the robot reported is lost
   and nothing is in the log twice or invented;
4. the agent of the final checkpoint has the log's model, exploration counters and
   step counter: equal to a replay of the whole log (voided intents included).

Benchmarks are not tests: nothing is asserted; every number printed is measured, and
the checks print what they found.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import qorl
from _loopback import free_port, logged_interactions
from qorl.envs.cupfinder.codec import task_spec
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.learner import replay_into


class Robot:
    """One ``serve-sim`` process (one boot) on a fixed address, with its own trace."""

    def __init__(self, address: str, trace: Path, time_scale: float, seed: int) -> None:
        self.trace = trace
        self.killed = False
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "qorl", "robot", "serve-sim", "--bind", address,
             "--time-scale", str(time_scale), "--seed", str(seed), "--trace", str(trace),
             "--quiet"],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip

    def kill(self) -> None:
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        self.killed = True

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)

    def entries(self) -> list[dict[str, Any]]:
        """The traced actions (a line cut short by the SIGKILL is left out)."""
        if not self.trace.exists():
            return []
        out = []
        for line in self.trace.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:
                pass
        return out


def has_run(log: Path) -> bool:
    """Whether the log holds a run (its settings were stored): then it is resumed."""
    db = log / "experience.sqlite"
    if not db.exists():
        return False
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return con.execute("SELECT 1 FROM meta WHERE key = 'method'").fetchone() is not None
        finally:
            con.close()
    except sqlite3.Error:
        return False


def learn(address: str, log: Path, n: int, resume: bool) -> list[str]:
    return [
        sys.executable, "-m", "qorl", "learn", "--robot", address, "--log", str(log),
        "--interactions", str(n), "--progress", "none", "--timeout", "1", "--retries", "8",
        "--checkpoint-every", "50", *(["--resume"] if resume else []),
    ]  # fmt: skip


def check(log: Path, robots: list[Robot], n: int) -> bool:
    ok = True
    with ExperienceLog(log) as db:
        integrity = db._db.execute("PRAGMA integrity_check").fetchone()[0]
        rows = list(db.experiences())
        events = db.events()
        voids = db.void_count()
        ckpt = db.latest_checkpoint()
        spec = task_spec()
        fresh = qorl.make_agent(
            "ps+de+tr", spec.n_observations, spec.n_actions, seed=0, potential=spec.potential
        )
        replay_into(fresh, db, None)
    print(f"1. integrity_check: {integrity}")
    ok &= integrity == "ok"
    steps = [e.step for e in rows]
    contiguous = steps == list(range(n))
    restarts = {step for step, kind, _ in events if kind in ("void", "new-episode")}
    broken = [
        b.step
        for a, b in zip(rows, rows[1:], strict=False)
        if b.episode == a.episode and (a.s2 != b.s or a.terminated or a.truncated)
    ]
    bad_episode = [
        b.step
        for a, b in zip(rows, rows[1:], strict=False)
        if b.episode != a.episode and not (a.terminated or a.truncated or b.step in restarts)
    ]
    print(
        f"2. {len(rows)} rows, steps 0..{n - 1} each once: {contiguous}; chain breaks inside "
        f"an episode: {len(broken)}; episode changes without an end or restart: "
        f"{len(bad_episode)}"
    )
    ok &= contiguous and not broken and not bad_episode
    executed = 0
    unreported = 0
    mismatched = 0
    for robot in robots:
        traced = robot.entries()
        executed += len(traced)
        boot = traced[0]["boot"] if traced else None
        mine = [(e.step, e.a, e.s2, e.r, e.terminated, e.truncated) for e in rows if e.boot == boot]
        expect = [
            (t["step"], t["action"], t["obs"], t["reward"], t["terminated"], t["truncated"])
            for t in traced
        ]
        if mine == expect:
            continue
        if robot.killed and mine == expect[:-1]:
            unreported += 1
            continue
        mismatched += 1
    print(
        f"3. {len(robots)} robot processes executed {executed} actions; the log holds "
        f"{len(rows)}; {unreported} killed robots' last action never reported (voided); "
        f"robots whose record differs from the log: {mismatched}"
    )
    ok &= mismatched == 0 and executed - unreported == len(rows)
    same = ckpt is not None and ckpt.step == n
    if ckpt is not None:
        agent = qorl.load_agent(ckpt.path)
        same &= agent.steps == fresh.steps == n + voids
        for part in ("model", "explorer"):
            live, again = getattr(agent, part).state_dict(), getattr(fresh, part).state_dict()
            same &= live.keys() == again.keys() and all(
                np.array_equal(live[k], again[k]) for k in live
            )
    print(
        f"4. final checkpoint at step {None if ckpt is None else ckpt.step}: model, "
        f"exploration counters and step counter ({fresh.steps} = {n} interactions + "
        f"{voids} voided) equal a replay of the log: {same}"
    )
    ok &= same
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=50)
    parser.add_argument("--robot-kills", type=int, default=6)
    parser.add_argument("--interactions", type=int, default=2000)
    parser.add_argument("--time-scale", type=float, default=8.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(
        f"qorl kill loop: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    robot_rounds = set(
        rng.choice(np.arange(1, args.kills), size=min(args.robot_kills, args.kills - 1),
                   replace=False).tolist()
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        log = root / "run"
        address = f"tcp://127.0.0.1:{free_port()}"
        robots = [Robot(address, root / "trace-0.jsonl", args.time_scale, args.seed)]
        start = time.monotonic()
        kills = 0
        try:
            while kills < args.kills:
                proc = subprocess.Popen(
                    learn(address, log, args.interactions, resume=has_run(log)),
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                time.sleep(float(rng.uniform(0.5, 6.0)))
                if proc.poll() is not None:  # it finished or failed before the kill
                    print(
                        f"  learner exited by itself with {proc.returncode} "
                        f"at {logged_interactions(log)}"
                    )
                    if proc.returncode == 0:
                        break
                    continue
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
                kills += 1
                if kills in robot_rounds:
                    robots[-1].kill()
                    k = len(robots)
                    robots.append(
                        Robot(address, root / f"trace-{k}.jsonl", args.time_scale, args.seed + k)
                    )
                print(
                    f"  kill {kills:3d}: {logged_interactions(log):5d} interactions logged"
                    + (" (and the robot)" if kills in robot_rounds else ""),
                    flush=True,
                )
            final = subprocess.run(
                learn(address, log, args.interactions, resume=True),
                capture_output=True,
                text=True,
                timeout=600,
            )
        finally:
            for robot in robots:
                robot.stop()
        wall = time.monotonic() - start
        print(f"final resume: exit {final.returncode}; {final.stderr.strip().splitlines()[-1]}")
        print(
            f"{kills} SIGKILLs of the learner, {len(robots) - 1} of the robot, "
            f"{args.interactions} interactions, {wall:.0f} s wall"
        )
        ok = final.returncode == 0 and check(log, robots, args.interactions)
        print(f"nothing lost, duplicated or corrupted: {ok}")


if __name__ == "__main__":
    main()
