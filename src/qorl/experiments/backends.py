"""Where runs execute: local worker processes (default) or Ray tasks.

Both backends execute the same :func:`qorl.experiments.runner.run_one` for the same
(config, method, run index) jobs, so identical seeds give identical results (wall
times aside). Finished runs found under the output folder (done marker with a
matching fingerprint) are loaded instead of being run again: that is how an
interrupted ``qorl reproduce`` or ``qorl sweep`` resumes.

* ``local``: ``workers == 1`` runs in this process; otherwise a
  :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start method and
  ``max_workers = workers``. Workers write their episode records as they happen.
  Numba kernels are compiled with ``cache=True``, so workers reuse compiled code.
* ``ray``: ``ray.init(address=..., num_cpus=...)`` (an existing cluster with
  ``address``; otherwise a local instance with ``workers`` CPUs), one Ray task per
  run (``num_cpus=1``). A task returns its :class:`RunResult` and the *driver* writes
  the files, so the output folder need not be shared with cluster nodes; a run is
  therefore stored when it finishes, not episode by episode. An address is checked
  before ``ray.init`` (:func:`check_ray_address`): a TCP connect with a short timeout
  (:data:`RAY_CONNECT_TIMEOUT`), then a throw-away subprocess that joins and leaves
  the cluster, killed after :data:`RAY_PROBE_TIMEOUT` seconds (a host that accepts
  TCP but is no Ray cluster would otherwise make ``ray.init`` retry for minutes).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qorl.experiments.config import ExperimentConfig
from qorl.experiments.runner import RunResult, load_run, run_one, write_run

BACKENDS: tuple[str, ...] = ("local", "ray")

#: Seconds to wait for a TCP connection to a Ray cluster before giving up.
RAY_CONNECT_TIMEOUT: float = 5.0

#: Seconds a probe subprocess may take to join (and leave) a Ray cluster.
RAY_PROBE_TIMEOUT: float = 30.0

#: Attempts (about one second each) ``ray.init(address=...)`` makes to reach the
#: cluster's GCS (Ray's own default is 20), via ``RAY_gcs_server_port_wait_time_s``
#: unless that is already set.
RAY_GCS_ATTEMPTS: int = 5


@contextlib.contextmanager
def _stderr_to_file() -> Iterator[None]:
    """Send file descriptor 2 to a temporary file (Ray's C++ core logs every failed
    connection attempt there), so that a failure is reported as one line."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)


@dataclass(frozen=True)
class RunJob:
    """One run to execute: run ``run_index`` of ``method`` under ``config``."""

    config: ExperimentConfig
    method: str
    run_index: int
    out_dir: str | None
    """Folder to store the run in (None: keep it in memory only)."""
    tensorboard_dir: str | None = None
    """Folder for TensorBoard event files, one subfolder per method and run (None: none)."""


ProgressCallback = Callable[[RunJob, RunResult, bool], None]
"""Called once per job as it completes: (job, result, was_loaded_from_disk)."""


def _execute_job(job: RunJob) -> RunResult:
    return run_one(job.config, job.method, job.run_index, job.out_dir, job.tensorboard_dir)


def _ray_execute_job(job: RunJob) -> RunResult:
    # On Ray the driver writes the files (cluster nodes may not share the folder).
    return run_one(job.config, job.method, job.run_index, None, job.tensorboard_dir)


def split_finished(jobs: Sequence[RunJob]) -> tuple[dict[int, RunResult], list[int]]:
    """(index -> loaded result for finished jobs, indices of jobs still to run)."""
    finished: dict[int, RunResult] = {}
    todo: list[int] = []
    for k, job in enumerate(jobs):
        loaded = None
        if job.out_dir is not None:
            loaded = load_run(
                job.out_dir, job.method, job.run_index, job.config.run_fingerprint(job.method)
            )
        if loaded is None:
            todo.append(k)
        else:
            finished[k] = loaded
    return finished, todo


def parse_address(address: str) -> tuple[str, int]:
    """``host:port`` (optionally ``ray://host:port``) -> (host, port); ValueError if bad."""
    text = address.strip()
    default_port = 6379
    if text.startswith("ray://"):
        text, default_port = text[len("ray://") :], 10001
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = text, str(default_port)
    if not host:
        raise ValueError(f"--address {address!r} is not host:port")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--address {address!r} has a bad port {port_text!r}") from None
    if not 0 < port < 65536:
        raise ValueError(f"--address {address!r} has a bad port {port}")
    return host, port


_PROBE = (
    "import ray\n"
    "ray.init(address={address!r}, include_dashboard=False, log_to_driver=False,"
    " configure_logging=False)\n"
    "ray.shutdown()\n"
)


def check_ray_address(
    address: str,
    timeout: float = RAY_CONNECT_TIMEOUT,
    probe_timeout: float = RAY_PROBE_TIMEOUT,
) -> None:
    """Raise ``ConnectionError`` (one line) unless ``address`` is a reachable Ray cluster.

    First a TCP connection with a ``timeout``; then (a host may accept TCP without
    being a Ray cluster, and ``ray.init`` can then hang for minutes) a throw-away
    subprocess that joins and leaves the cluster, killed after ``probe_timeout``
    seconds. ``auto`` skips the TCP step.
    """
    if address != "auto":
        host, port = parse_address(address)
        try:
            with socket.create_connection((host, port), timeout=timeout):
                pass
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise ConnectionError(
                f"cannot reach the Ray cluster at {address!r} ({reason})"
            ) from None
    env = {**os.environ}
    env.setdefault("RAY_gcs_server_port_wait_time_s", str(RAY_GCS_ATTEMPTS))
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE.format(address=address)],
            capture_output=True,
            text=True,
            timeout=probe_timeout,
            env=env,
        )
    except subprocess.TimeoutExpired:
        raise ConnectionError(
            f"cannot reach the Ray cluster at {address!r} (no answer within {probe_timeout:g} s)"
        ) from None
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.strip().splitlines() if "Error" in ln]
        reason = lines[-1].strip() if lines else f"exit code {proc.returncode}"
        raise ConnectionError(f"cannot reach the Ray cluster at {address!r} ({reason})")


def run_jobs(
    jobs: Sequence[RunJob],
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    on_result: ProgressCallback | None = None,
    check_address: bool = True,
) -> list[RunResult]:
    """Execute ``jobs`` (skipping finished ones) and return results in job order.

    With ``backend="ray"`` and an ``address``, the cluster is first probed with
    :func:`check_ray_address` unless ``check_address`` is False (already done)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if workers <= 0:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address needs --backend ray")
    finished, todo = split_finished(jobs)
    results: dict[int, RunResult] = dict(finished)
    for k in sorted(finished):
        if on_result is not None:
            on_result(jobs[k], finished[k], True)

    def done(k: int, result: RunResult) -> None:
        results[k] = result
        if on_result is not None:
            on_result(jobs[k], result, False)

    if todo:
        if backend == "local":
            _run_local([jobs[k] for k in todo], todo, workers, done)
        else:
            _run_ray([jobs[k] for k in todo], todo, workers, address, check_address, done)
    return [results[k] for k in range(len(jobs))]


def _run_local(
    jobs: Sequence[RunJob],
    indices: Sequence[int],
    workers: int,
    done: Callable[[int, RunResult], None],
) -> None:
    if workers == 1 or len(jobs) == 1:
        for k, job in zip(indices, jobs, strict=True):
            done(k, _execute_job(job))
        return
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context)
    try:
        pending: dict[Future[RunResult], int] = {
            pool.submit(_execute_job, job): k for k, job in zip(indices, jobs, strict=True)
        }
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                k = pending.pop(future)
                done(k, future.result())
    except BaseException:
        # Interrupted or a run failed: drop queued runs, stop the workers now (their
        # unfinished runs have no done marker and are redone on resume).
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        raise
    else:
        pool.shutdown(wait=True)


def _run_ray(
    jobs: Sequence[RunJob],
    indices: Sequence[int],
    workers: int,
    address: str | None,
    check_address: bool,
    done: Callable[[int, RunResult], None],
) -> None:
    try:
        import ray
    except ImportError:  # pragma: no cover - ray is an optional extra
        raise ValueError("--backend ray needs Ray: pip install 'qorl[ray]'") from None
    started_here = False
    if not ray.is_initialized():
        if address is not None and check_address:
            check_ray_address(address)
        try:
            init_kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            if address is None:
                init_kwargs["num_cpus"] = workers
                ray.init(**init_kwargs)
            else:
                init_kwargs["address"] = address
                os.environ.setdefault("RAY_gcs_server_port_wait_time_s", str(RAY_GCS_ATTEMPTS))
                with _stderr_to_file():
                    ray.init(**init_kwargs)
        except Exception as exc:  # ConnectionError, RuntimeError, ... -> one line
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ConnectionError(f"cannot start or join Ray ({first})") from None
        started_here = True
    try:
        task = ray.remote(num_cpus=1)(_ray_execute_job)
        refs: dict[Any, int] = {task.remote(job): k for k, job in zip(indices, jobs, strict=True)}
        by_index = dict(zip(indices, jobs, strict=True))
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                k = refs.pop(ref)
                result: RunResult = ray.get(ref)
                out_dir = by_index[k].out_dir
                if out_dir is not None:
                    write_run(Path(out_dir), result)
                done(k, result)
    finally:
        if started_here:
            ray.shutdown()
