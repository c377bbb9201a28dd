"""A newcomer's first hour: the README's set-up and examples work as written, the
scripts recover from a wrong Python, and the command line neither mixes results,
nor hides its defaults, nor answers a mistake with a traceback."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from qorl.cli import build_parser, main

from ._faults import (
    PYTHON,
    assert_clear_error,
    free_port,
    in_mount_namespace,
    mounts_available,
    read_only,
    run,
    wait_for,
)

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
TINY = [
    "--methods", "q", "--runs", "1", "--interactions", "200", "--eval-every", "0",
    "--eval-layouts", "2", "--workers", "1", "--no-progress",
]  # fmt: skip


def _main(capsys: pytest.CaptureFixture[str], *argv: str) -> subprocess.CompletedProcess[str]:
    capsys.readouterr()
    rc = main(list(argv))
    out = capsys.readouterr()
    return subprocess.CompletedProcess(list(argv), rc, out.out, out.err)


# ------------------------------------------------------------------ 14: the README
def test_the_readme_says_how_to_run_qorl_and_python_from_the_venv() -> None:
    setup = README.split("## Set-up and the two commands")[1].split("## Quick start")[0]
    for needle in (
        "source .venv/bin/activate",
        ".venv/bin/qorl",
        ".venv/bin/python",
        "what they install, and where",
        "~/.cache/pip",
    ):
        assert needle.lower() in setup.lower(), needle
    # disk use and the time of both commands, measured on a 2-core machine
    assert re.search(r"\d(\.\d)? GB", setup)
    assert "2 cores" in setup or "2-core" in setup
    for script in ("main", "test"):
        assert re.search(rf"`bash scripts/{script}\.sh`[^|\n]*\| \d+(\.\d+)? min", setup), script
    assert "DISK_AND_TIME" not in README


# ------------------------------------------------------------------ 15: a wrong Python
def _fake_python(tmp: Path) -> Path:
    """A `python3` whose venvs have no pip: `_venv.sh` then stops right after making
    the venv, without downloading anything."""
    real = shutil.which("python3") or sys.executable
    fake = tmp / "python-nopip"
    venv_without_pip = f'exec {real} -m venv --without-pip "$3"'
    fake.write_text(
        "#!/bin/sh\n"
        f'if [ "$1" = "-m" ] && [ "$2" = "venv" ]; then {venv_without_pip}; fi\n'
        f'exec {real} "$@"\n'
    )
    fake.chmod(0o755)
    return fake


def _wrong_python_venv(venv: Path, tmp: Path) -> str:
    candidates = [str(p) for p in sorted(Path.home().glob(".pyenv/versions/3.10*/bin/python3.10"))]
    candidates += [c for c in (shutil.which("python3.10"),) if c]
    old = next((c for c in candidates if run([c, "--version"]).returncode == 0), None)
    if old is not None:
        subprocess.run([str(old), "-m", "venv", "--without-pip", str(venv)], check=True)
        return "3.10"
    (venv / "bin").mkdir(parents=True)
    broken = venv / "bin" / "python"
    broken.write_text("#!/bin/sh\necho 'python: cannot run' >&2\nexit 1\n")
    broken.chmod(0o755)
    return "no working python"


def test_venv_sh_rebuilds_a_venv_made_with_a_wrong_python(tmp_path: Path) -> None:
    checkout = tmp_path / "checkout"
    (checkout / "scripts").mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "_venv.sh", checkout / "scripts" / "_venv.sh")
    (checkout / "pyproject.toml").write_text('[project]\nname = "x"\nversion = "0"\n')
    found = _wrong_python_venv(checkout / ".venv", tmp_path)
    env = {**os.environ, "PYTHON": str(_fake_python(tmp_path)), "PIP_NO_INDEX": "1"}
    done = run(["bash", "-c", "source scripts/_venv.sh"], cwd=checkout, env=env, timeout=120)
    assert re.search(
        rf"\.venv has Python {found}\S*, qorl needs >= 3\.11: rebuilding it", done.stderr
    )
    version = subprocess.run(
        [
            str(checkout / ".venv" / "bin" / "python"),
            "-c",
            "import sys; print(sys.version_info >= (3, 11))",
        ],
        capture_output=True,
        text=True,
    )
    assert version.stdout.strip() == "True"
    # the install did not finish (no pip here): no stamp, so the next run installs again
    assert not list((checkout / ".venv").glob(".qorl-installed*"))
    # a wrong interpreter to build with is named, with what to do
    env["PYTHON"] = str(tmp_path / "no-such-python")
    shutil.rmtree(checkout / ".venv")
    done = run(["bash", "-c", "source scripts/_venv.sh"], cwd=checkout, env=env)
    assert done.returncode == 2
    assert "is not Python >= 3.11 (" in done.stderr
    assert "install one, or point PYTHON at it" in done.stderr


# ------------------------------------------------------------------ 16: no mixed folders
def test_reproduce_never_mixes_settings_in_one_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    first = _main(capsys, "reproduce", *TINY, "--out", str(out))
    assert first.returncode == 0, first.stderr
    marker = out / "runs" / "q" / "run_000.done.json"
    stamp = marker.stat().st_mtime_ns
    other = _main(capsys, "reproduce", *TINY, "--interactions", "300", "--out", str(out))
    assert other.returncode == 2
    line = other.stderr.strip()
    assert "holds runs made with other settings: interactions 300 (folder: 200)" in line
    assert "pass --force to replace them" in line and len(line.splitlines()) == 1
    assert marker.stat().st_mtime_ns == stamp  # untouched
    same = _main(capsys, "reproduce", *TINY, "--out", str(out))  # same settings: resumed
    assert same.returncode == 0 and "(1 resumed from disk)" in same.stdout
    forced = _main(
        capsys, "reproduce", *TINY, "--interactions", "300", "--runs", "2", "--force",
        "--out", str(out),
    )  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    markers = sorted((out / "runs").rglob("*.done.json"))
    assert [m.name for m in markers] == ["run_000.done.json", "run_001.done.json"]
    assert {json.loads(m.read_text())["interactions"] for m in markers} == {300}
    assert json.loads((out / "config.json").read_text())["interactions"] == 300


# ------------------------------------------------------------------ 17: no tracebacks
def test_learn_with_a_log_that_cannot_be_made(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    address = f"tcp://127.0.0.1:{free_port()}"
    cmd = [PYTHON, "-m", "qorl", "learn", "--robot", address, "--log", str(blocker / "log")]
    assert_clear_error(run(cmd), "cannot create the log directory", "Not a directory")
    assert_clear_error(run(cmd[:-1] + [""]), "--log must name a run directory")


def test_watch_checks_its_output_before_training(tmp_path: Path) -> None:
    base = [PYTHON, "-m", "qorl", "watch", "--display", "gif", "--interactions", "8"]
    folder = tmp_path / "frames"
    folder.mkdir()
    for output, needle in (
        (str(folder), "is a directory; name a .gif file in it"),
        (str(tmp_path / "a.png"), "must end in .gif"),
        (str(tmp_path / "missing" / "a.gif"), "does not exist"),
    ):
        done = run([*base, "--output", output])
        assert_clear_error(done, needle)
        assert "episode" not in done.stdout  # refused before training
    if mounts_available():
        ro = tmp_path / "ro"
        ro.mkdir()
        done = in_mount_namespace(read_only(ro), [*base, "--output", str(ro / "a.gif")])
        assert_clear_error(done, "cannot write in", "Read-only file system")
        assert "episode" not in done.stdout


def test_watch_memory_stays_flat_and_an_interrupt_keeps_the_frames(tmp_path: Path) -> None:
    from PIL import Image

    def peak_kb(frames: int) -> int:
        gif = tmp_path / f"a{frames}.gif"
        proc = subprocess.Popen(
            [PYTHON, "-m", "qorl", "watch", "--display", "gif", "--interactions", str(frames),
             "--every", "1", "--output", str(gif), "--method", "ps"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        out, err = proc.communicate()
        assert proc.returncode == 0, err
        assert f"the GIF ({frames} frames, every 1th step) goes to {gif}" in out
        assert Image.open(gif).n_frames == frames
        return int(usage.ru_maxrss)

    # 540 more RGB frames of 800x480 would take 620 MB more if they were kept; the GIF is
    # streamed, so the peak is that of the process (interpreter, numba, matplotlib) either way
    small, large = peak_kb(60), peak_kb(600)
    assert large - small < 100_000, f"peak {small / 1e3:.0f} MB -> {large / 1e3:.0f} MB"

    partial = tmp_path / "partial.gif"
    proc = subprocess.Popen(
        [PYTHON, "-m", "qorl", "watch", "--display", "gif", "--interactions", "100000",
         "--every", "2", "--output", str(partial)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # a shell's background job ignores SIGINT, and a child would inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:

        def frames_written() -> bool:
            return any(p.stat().st_size > 200_000 for p in tmp_path.glob(".partial.gif.*.tmp"))

        wait_for(frames_written, 120, "the first frames")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130 and "Traceback" not in err
    frames = int(re.search(r"wrote (\d+) frames", out).group(1))  # type: ignore[union-attr]
    assert frames > 0 and Image.open(partial).n_frames == frames
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


# ------------------------------------------------------------------ 18: the command line
def test_version() -> None:
    done = run([PYTHON, "-m", "qorl", "--version"])
    assert done.returncode == 0 and re.fullmatch(r"qorl \d+\.\d+\.\d+\S*\n", done.stdout)


def _subcommand(name: str) -> Any:
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices[name]  # type: ignore[index]


@pytest.mark.parametrize("command", ["reproduce", "sweep", "baselines", "watch", "learn"])
def test_help_shows_every_default_readably(command: str) -> None:
    text = _subcommand(command).format_help()
    assert "qorl." not in text and "DEFAULT_" not in text  # no Python names as defaults
    for action in _subcommand(command)._actions:
        if action.help in (None, "==SUPPRESS==") or action.dest == "help":
            continue
        if action.default or action.choices:
            assert "default" in action.help, (command, action.dest, action.help)
    if command in ("reproduce", "sweep"):
        assert "Boltzmann temperature for all methods (default 0.02)" in " ".join(text.split())


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_an_empty_out_is_refused(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    monkeypatch.chdir(tmp_path)
    grid = ["--grid", "tau=0.1"] if command == "sweep" else []
    done = _main(capsys, command, *grid, *TINY, "--out", "")
    assert done.returncode == 2 and "--out must name a folder, got ''" in done.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written into the current folder


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_backend_ray_without_ray_fails_before_drawing_or_writing(
    command: str, tmp_path: Path
) -> None:
    shadow = tmp_path / "no-ray"
    (shadow / "ray").mkdir(parents=True)
    (shadow / "ray" / "__init__.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    env = {**os.environ, "PYTHONPATH": str(shadow)}
    grid = ["--grid", "tau=0.1"] if command == "sweep" else []
    args = [c for c in TINY if c != "--no-progress"]  # the progress bar is on
    out = tmp_path / "out"
    done = run(
        [PYTHON, "-m", "qorl", command, *grid, *args, "--backend", "ray", "--out", str(out)],
        env=env,
    )
    assert_clear_error(done, "--backend ray needs Ray", "pip install 'qorl[ray]'")
    assert len(done.stderr.strip().splitlines()) == 1  # no progress bar was drawn
    assert not out.exists()
    assert "qorl[ray]" in README


def test_sweep_runs_a_method_that_ignores_the_parameter_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    args = [*TINY[2:], "--methods", "q,ps+de", "--grid", "epsilon=0.01,0.05", "--out", str(out)]
    done = _main(capsys, "sweep", *args)
    assert done.returncode == 0, done.stderr
    assert "q 1 setting(s) for 2 points (3 runs instead of 4)" in done.stderr
    assert "1 shared between points" in done.stdout
    points = ["epsilon=0.01", "epsilon=0.05"]
    q_runs = [(out / p / "runs" / "q" / "run_000.episodes.csv").read_text() for p in points]
    assert q_runs[0] == q_runs[1]  # the same run, in both complete point folders
    ps = [(out / p / "runs" / "ps+de" / "run_000.episodes.csv").read_text() for p in points]
    assert ps[0] != ps[1]
    again = _main(capsys, "sweep", *args)  # resumed: nothing runs again
    assert (
        again.returncode == 0 and "(3 resumed from disk, 1 shared between points)" in again.stdout
    )


def test_the_readme_real_time_example_works_as_written(tmp_path: Path) -> None:
    block = README.split("A first real-time run")[1].split("```bash\n")[1].split("```")[0]
    commands = [line.split("#")[0].strip() for line in block.splitlines()]
    serve = next(c for c in commands if c.startswith("qorl robot serve-sim"))
    learn = next(c for c in commands if c.startswith("qorl learn"))
    port = str(free_port())

    def argv(command: str) -> list[str]:
        words = command.rstrip("&").split()
        return [PYTHON, "-m", "qorl", *[w.replace("5555", port) for w in words[1:]]]

    serve_argv = argv(serve)
    if "--bind" not in serve_argv:
        serve_argv += ["--bind", f"tcp://127.0.0.1:{port}"]  # the documented default, moved
    robot = subprocess.Popen(serve_argv, cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        done = run(argv(learn), cwd=tmp_path, timeout=120)
    finally:
        robot.terminate()
        robot.wait(timeout=10)
    assert done.returncode == 0, done.stderr
    assert "200 interactions this run (200 in the log)" in done.stderr
    assert (tmp_path / "runs" / "first" / "experience.sqlite").exists()
