"""Real-time quasi-online learning: decision latency, backups per action, the paper's long run.

Usage::

    .venv/bin/python bench/realtime.py [--time-scale 20] [--short 300] [--long 4000] [--real 50]
    .venv/bin/python bench/realtime.py --curve [--short 300]

The simulated robot is ``qorl robot serve-sim`` in a separate process (real ZeroMQ
transport on loopback), at the paper's 0.4 s per action divided by ``--time-scale``.
The learner is ``ps+de+tr`` with the durable SQLite log. In one run it measures:

1. **anytime** (this package's loop, the paper's parallel anytime PS): plan in slices
   until the observation arrives; ``--short`` interactions;
2. **serial** baseline (PS that blocks): after each observation, observe, plan a fixed
   2000 backups, then choose and send -- the robot waits meanwhile; same robot, log
   and agent settings, ``--short`` interactions;
3. the same anytime loop with ``synchronous=FULL`` (an fsync per commit);
   3b. anytime vs serial once more with the Dyna baseline (value-iteration sweeps,
   which, unlike PS, rarely run out of work);
4. the paper's run: ``--long`` interactions of anytime learning (time-scaled), with its
   total number of value updates; then ``--real`` more interactions at the *unscaled*
   0.4 s per action continuing from the same agent (resume), to measure how many
   backups one real 0.4 s action affords with a model learned for ``--long`` steps.

With ``--curve`` it measures instead the cost of an authenticated, encrypted link: the
anytime loop over an open link, then over a CURVE link (``qorl robot keys``; the robot
with ``--keys``, the learner with the learner keys), ``--short`` interactions each, in
that order and then once more in the other order, and prints the p99 ratio.

With ``--foxglove`` it measures only the cost of the live view instead: the anytime loop
without it and with it (``qorl learn --foxglove``: the Foxglove WebSocket server and one
connected client subscribed to every channel, reading all it is sent), ``--short``
interactions each, alternating ``--repeats`` times in one session; the p99 latencies of
the pooled decisions of each arm and their ratio (needs ``qorl[viz]`` and websockets;
the client is a process of its own, as Foxglove is).

Decision latency = observation received -> next action sent (``time.perf_counter``).
Benchmarks are not tests: nothing is asserted; every number printed is measured.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import qorl
from qorl.envs.cupfinder.codec import task_spec
from qorl.loop.steps import Callback, StepMetrics, Transition
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.learner import RealTimeConfig, RealTimeLearner, resume_agent
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_address
from qorl.realtime.transport import LearnerKeys, load_learner_keys, make_keys
from qorl.realtime.zmq_robot import RemoteRobot


class Server(SimRobotProcess):
    """The simulated CupFinder robot in its own process (the real robot's situation)."""

    def __init__(self, time_scale: float, seed: int, keys: Path | None = None) -> None:
        super().__init__(
            free_loopback_address(),
            action_time=0.4,
            time_scale=time_scale,
            seed=seed,
            quiet=True,
            stderr="inherit",
            keys=keys,
        )
        self.start()


def _agent(seed: int, method: str = "ps+de+tr") -> Any:
    """The paper's robot agent: the paper experiment's settings (the planning work per
    action, and so the latencies, depend on gamma and theta)."""
    from qorl.experiments.config import paper_agent_kwargs

    spec = task_spec()
    potential = spec.potential if method.endswith("+tr") else None
    return qorl.make_agent(
        method,
        spec.n_observations,
        spec.n_actions,
        seed=seed,
        potential=potential,
        **paper_agent_kwargs(method),
    )


def _stats(
    name: str, latencies: list[float], backups: list[int], util: list[float], action_s: list[float]
) -> dict[str, float]:
    lat = np.asarray(latencies) * 1e3
    row = {
        "p50": float(np.percentile(lat, 50)),
        "p99": float(np.percentile(lat, 99)),
        "max": float(lat.max()),
        "backups": float(np.mean(backups)),
        "util": float(np.mean(util)) if util else float("nan"),
        "action_ms": float(np.mean(action_s)) * 1e3,
    }
    print(
        f"  {name:<26} latency p50 {row['p50']:7.3f} ms  p99 {row['p99']:7.3f} ms  "
        f"max {row['max']:7.2f} ms | {row['backups']:7.0f} backups/action | "
        f"idle used {row['util']:5.1%} | action {row['action_ms']:.1f} ms",
        flush=True,
    )
    return row


class _SwitchCounter:
    """Wraps a robot: counts involuntary context switches between receipt and next send.

    A decision during which the OS preempted the learner (another process took the
    CPU) shows up as a latency spike that is not the learner's own work.
    """

    def __init__(self, robot: RemoteRobot) -> None:
        self.robot = robot
        self.at_receipt: int | None = None
        self.preempted: dict[int, bool] = {}  # step sent -> preempted since the last receipt
        self._send, self._poll = robot.send_action, robot.poll
        robot.send_action = self.send_action  # type: ignore[method-assign]
        robot.poll = self.poll  # type: ignore[method-assign]

    @staticmethod
    def _nivcsw() -> int:
        return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw

    def send_action(self, step: int, action: int) -> None:
        self._send(step, action)
        if self.at_receipt is not None:
            self.preempted[step] = self._nivcsw() > self.at_receipt
            self.at_receipt = None

    def poll(self, timeout: float = 0.0) -> Any:
        result = self._poll(timeout)
        if result is not None:
            self.at_receipt = self._nivcsw()
        return result


class _Collect(Callback):
    """Keeps every interaction's metrics."""

    def __init__(self) -> None:
        self.metrics: list[StepMetrics] = []

    def on_step(self, agent: Any, transition: Transition) -> bool | None:
        if transition.metrics is not None:
            self.metrics.append(transition.metrics)
        return None


def run_anytime(
    address: str,
    log_dir: Path,
    n: int,
    seed: int,
    *,
    sync: str = "NORMAL",
    resume: bool = False,
    method: str = "ps+de+tr",
    keys: LearnerKeys | None = None,
    label: str | None = None,
    foxglove: bool = False,
) -> tuple[dict[str, float], Any, list[StepMetrics]]:
    robot = RemoteRobot(address, timeout=2.0, keys=keys)
    switches = _SwitchCounter(robot)
    log = ExperienceLog(log_dir, synchronous=sync)
    agent, replayed, _ = resume_agent(log, lambda: _agent(seed, method), qorl.load_agent)
    if resume and replayed:
        agent.plan(max_updates=2000 * replayed, deadline=time.perf_counter() + 5)
    collect = _Collect()
    metrics = collect.metrics
    start = log.count()
    hooks: list[Any] = [collect]
    view: _Viewed | None = None
    if foxglove:
        view = _Viewed(agent, log)
        hooks.append(view.view)
    learner = RealTimeLearner(
        robot, agent, log, RealTimeConfig(interactions=start + n), callbacks=hooks
    )
    t0 = time.perf_counter()
    summary = learner.run()
    wall = time.perf_counter() - t0
    if view is not None:
        view.close()
    robot.close()
    log.close()
    if label is None:
        label = f"anytime ({sync.lower()})" if method == "ps+de+tr" else f"anytime {method}"
    if foxglove:
        label += " + foxglove"
    row = _stats(
        label,
        [m.latency for m in metrics if m.latency is not None],
        [m.backups for m in metrics],
        [m.utilisation for m in metrics],
        [m.action for m in metrics],
    )
    row.update(
        wall=wall,
        updates=float(agent.updates),
        episodes=float(summary.episodes),
        targets=float(summary.targets),
    )
    timed = [m for m in metrics if m.latency is not None and m.step + 1 in switches.preempted]
    if timed:
        lat = np.asarray([m.latency for m in timed])
        pre = np.asarray([switches.preempted[m.step + 1] for m in timed])
        parts = {
            k: np.asarray([getattr(m, k) for m in timed]) * 1e3
            for k in ("log_time", "agent_time", "send_time")
        }
        slow = lat > 1e-3
        clean = lat[~pre]
        print(
            f"  {'':<26} split p50 / p99: "
            + ", ".join(
                f"{k.split('_')[0]} {np.percentile(v, 50):.3f} / {np.percentile(v, 99):.3f} ms"
                for k, v in parts.items()
            ),
            flush=True,
        )
        print(
            f"  {'':<26} OS preempted the learner during {pre.mean():.1%} of decisions; "
            f"{int(slow.sum())} decisions took > 1 ms, {int((slow & pre).sum())} of them preempted"
            + (
                ""
                if not slow.any()
                else "; their mean split: "
                + ", ".join(f"{k.split('_')[0]} {v[slow].mean():.2f} ms" for k, v in parts.items())
            )
            + f"; p99 of the {len(clean)} unpreempted decisions: "
            f"{np.percentile(clean, 99) * 1e3 if len(clean) else float('nan'):.3f} ms",
            flush=True,
        )
        row.update(p99_clean=float(np.percentile(clean, 99) * 1e3) if len(clean) else float("nan"))
    return row, agent, metrics


#: A Foxglove WebSocket client (the tests' one), run as a process of its own as Foxglove is.
_CLIENT = Path(__file__).resolve().parents[1] / "tests" / "realtime" / "_foxglove_client.py"


class _Viewed:
    """``qorl learn --foxglove`` on a free loopback port, and one client (another
    process, as Foxglove is) subscribed to every channel, reading all it is sent."""

    def __init__(self, agent: Any, log: ExperienceLog) -> None:
        from qorl.realtime.channels import TOPICS
        from qorl.realtime.live_view import LiveView, Publisher, open_sinks

        self.sinks = open_sinks("127.0.0.1:0", None)
        self.view = LiveView(Publisher(self.sinks), agent, log)
        self.client = subprocess.Popen(
            [sys.executable, str(_CLIENT), str(self.sinks.port), ",".join(TOPICS)],
            stdout=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 60
        while self.sinks.subscriptions < len(TOPICS):  # the client is in place
            if time.monotonic() > deadline or self.client.poll() is not None:
                raise RuntimeError("the Foxglove client did not subscribe")
            time.sleep(0.05)
        self.view.start({**log.meta(), "run": log.run_id()})

    def close(self) -> None:
        from qorl.realtime.live_view import close_view

        line = close_view(self.view, self.sinks)
        out, _ = self.client.communicate(timeout=60)
        print(f"  {'':<26} foxglove: {line}; the client received {out.strip()}")


def run_foxglove(address: str, root: Path, n: int, seed: int, repeats: int) -> None:
    """Decision latency without and with the live view and one client, alternating."""
    pooled: dict[bool, list[float]] = {False: [], True: []}
    for r in range(repeats):
        for viewed in (False, True):
            _, _, metrics = run_anytime(
                address, root / f"fox-{viewed}-{r}", n, seed + r, foxglove=viewed
            )
            pooled[viewed] += [m.latency for m in metrics if m.latency is not None]
    p99 = {k: float(np.percentile(np.asarray(v) * 1e3, 99)) for k, v in pooled.items()}
    p50 = {k: float(np.percentile(np.asarray(v) * 1e3, 50)) for k, v in pooled.items()}
    print(
        f"  pooled over {repeats} runs each: without the view p50 {p50[False]:.3f} ms, p99 "
        f"{p99[False]:.3f} ms ({len(pooled[False])} decisions); with it p50 {p50[True]:.3f} "
        f"ms, p99 {p99[True]:.3f} ms ({len(pooled[True])}); p99 ratio "
        f"{p99[True] / p99[False]:.2f}x"
    )


def run_serial(
    address: str, log_dir: Path, n: int, seed: int, budget: int = 2000, method: str = "ps+de+tr"
) -> dict[str, float]:
    """The blocking baseline: observe, plan ``budget`` backups, then act; idle while moving."""
    robot = RemoteRobot(address, timeout=2.0)
    switches = _SwitchCounter(robot)
    log = ExperienceLog(log_dir)
    agent = _agent(seed, method)
    latencies: list[float] = []
    backups: list[int] = []
    action_s: list[float] = []
    state: int | None = None
    episode = -1
    prev: float | None = None
    boot, r_ep = "", 0
    for step in range(n):
        if state is None:
            first = robot.reset(timeout=5)
            state, episode, prev = first.obs, episode + 1, None
            boot, r_ep = first.boot, first.episode
        done = agent.plan(max_updates=budget) if prev is not None else 0
        action = agent.act(state)
        log.begin_step(step, episode, state, action, boot=boot, robot_episode=r_ep)
        robot.send_action(step, action)
        sent = time.perf_counter()
        if prev is not None:
            latencies.append(sent - prev)
            backups.append(done)
        result = robot.wait(10.0)
        action_s.append(result.received - sent)
        log.complete_step(step, result.reward, result.obs, result.terminated, result.truncated)
        agent.observe(state, action, result.reward, result.obs, result.terminated)
        prev = result.received
        state = None if result.terminated or result.truncated else result.obs
    robot.close()
    log.close()
    name = "PS" if method == "ps+de+tr" else method
    row = _stats(f"serial {name} ({budget} blocking)", latencies, backups, [], action_s)
    flags = np.asarray(list(switches.preempted.values()))
    print(f"  {'':<26} OS preempted the learner during {flags.mean():.1%} of decisions", flush=True)
    return row


def run_curve(args: argparse.Namespace, root: Path) -> None:
    """Decision latency over an open and over a CURVE link, same robot settings."""
    robot_keys, learner_keys = make_keys(root / "keys")
    keys = load_learner_keys(learner_keys)
    open_server = Server(args.time_scale, args.seed)
    curve_server = Server(args.time_scale, args.seed, keys=robot_keys)
    try:
        RemoteRobot(open_server.address, timeout=5.0, retries=6).close()  # wait until up
        RemoteRobot(curve_server.address, timeout=5.0, retries=6, keys=keys).close()
        run_anytime(open_server.address, root / "warmup", 20, args.seed)
        print(
            f"\nCURVE: {args.short} interactions each, fresh agent, open then CURVE then "
            "CURVE then open:"
        )
        rows: dict[str, list[dict[str, float]]] = {"open": [], "curve": []}
        for k, kind in enumerate(("open", "curve", "curve", "open")):
            address = curve_server.address if kind == "curve" else open_server.address
            row, _, _ = run_anytime(
                address,
                root / f"{kind}-{k}",
                args.short,
                args.seed,
                keys=keys if kind == "curve" else None,
                label=f"anytime, {'CURVE' if kind == 'curve' else 'open'} link",
            )
            rows[kind].append(row)
        p99 = {kind: float(np.mean([r["p99"] for r in got])) for kind, got in rows.items()}
        p50 = {kind: float(np.mean([r["p50"] for r in got])) for kind, got in rows.items()}
        clean = {
            kind: float(np.mean([r.get("p99_clean", np.nan) for r in got]))
            for kind, got in rows.items()
        }
        print(
            f"  mean of two runs: p50 open {p50['open']:.3f} ms, CURVE {p50['curve']:.3f} ms; "
            f"p99 open {p99['open']:.3f} ms, CURVE {p99['curve']:.3f} ms; "
            f"p99 CURVE / open: {p99['curve'] / p99['open']:.2f}x; p99 of unpreempted "
            f"decisions open {clean['open']:.3f} ms, CURVE {clean['curve']:.3f} ms "
            f"({clean['curve'] / clean['open']:.2f}x)"
        )
    finally:
        open_server.stop()
        curve_server.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--time-scale", type=float, default=20.0)
    parser.add_argument("--short", type=int, default=300)
    parser.add_argument("--long", type=int, default=4000)
    parser.add_argument("--real", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--curve", action="store_true", help="measure only the open vs CURVE link latency"
    )
    parser.add_argument("--foxglove", action="store_true", help="measure the live view's cost only")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"qorl realtime bench: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    action_ms = 400.0 / args.time_scale
    print(
        f"robot: serve-sim CupFinder, 0.4 s/action / {args.time_scale:g} = {action_ms:.1f} "
        "ms/action, "
        f"separate process over tcp loopback; learner ps+de+tr, SQLite WAL log"
    )
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.curve:
            run_curve(args, root)
            return
        server = Server(args.time_scale, args.seed)
        try:
            RemoteRobot(server.address, timeout=5.0, retries=6).close()  # wait until up
            # warm-up: JIT-compile / load the numba caches outside the measurement
            run_anytime(server.address, root / "warmup", 20, args.seed)
            if args.foxglove:
                print(
                    f"\nthe live view's cost: {args.short} interactions per run, without and "
                    f"with --foxglove and one client, alternating {args.repeats} times:"
                )
                run_foxglove(server.address, root, args.short, args.seed, args.repeats)
                return
            print(f"\n1-3. {args.short} interactions each, fresh agent:")
            anytime, _, _ = run_anytime(server.address, root / "anytime", args.short, args.seed)
            serial = run_serial(server.address, root / "serial", args.short, args.seed)
            full, _, _ = run_anytime(
                server.address, root / "full", args.short, args.seed, sync="FULL"
            )
            print(
                "  ratio backups/action anytime / serial: "
                f"{anytime['backups'] / serial['backups']:.2f}; "
                f"p99 latency serial / anytime: {serial['p99'] / anytime['p99']:.1f}x; "
                f"p99 FULL / NORMAL: {full['p99'] / anytime['p99']:.1f}x"
            )
            print(
                f"\n3b. the same comparison for Dyna (value-iteration sweeps), {args.short} each:"
            )
            dyna_any, _, _ = run_anytime(
                server.address, root / "dyna-any", args.short, args.seed, method="dyna"
            )
            dyna_ser = run_serial(
                server.address, root / "dyna-ser", args.short, args.seed, method="dyna"
            )
            print(
                "  ratio backups/action anytime / serial: "
                f"{dyna_any['backups'] / dyna_ser['backups']:.2f}; "
                f"p50 latency serial / anytime: {dyna_ser['p50'] / dyna_any['p50']:.1f}x"
            )
            if args.long <= 0:
                return
            print(f"\n4. the paper's run: {args.long} interactions at {action_ms:.1f} ms/action:")
            long_dir = root / "long"
            longrun, agent, metrics = run_anytime(server.address, long_dir, args.long, args.seed)
            print(
                f"  total value updates: {int(longrun['updates'])} in {longrun['wall']:.0f} s wall "
                f"({longrun['episodes']:.0f} episodes ended, {longrun['targets']:.0f} "
                "reached the target)"
            )
            last = metrics[-500:]
            late_bpa = float(np.mean([m.backups for m in last]))
            late_util = float(np.mean([m.utilisation for m in last]))
            rate = sum(m.backups for m in last) / max(1e-9, sum(m.planning for m in last))
            print(
                f"  last 500 interactions: {late_bpa:.0f} backups/action, idle used "
                f"{late_util:.1%}, "
                f"planner rate {rate:,.0f} backups/s while planning"
            )
        finally:
            server.stop()
        if args.real > 0:
            print(
                f"\n5. {args.real} more interactions at the unscaled 0.4 s/action, "
                f"continuing the {args.long}-interaction agent (resume):"
            )
            real = Server(1.0, args.seed + 1)
            try:
                RemoteRobot(real.address, timeout=5.0, retries=6).close()
                row, agent2, m2 = run_anytime(
                    real.address, long_dir, args.real, args.seed, resume=True
                )
                print(
                    f"  -> at 0.4 s/action: {row['backups']:.0f} backups/action measured over "
                    f"{args.real} actions; x {args.long} interactions = "
                    f"{row['backups'] * args.long:,.0f} (extrapolated, labelled as such)"
                )
            finally:
                real.stop()


if __name__ == "__main__":
    main()
