"""`qorl vision calibrate` and the `--target` options: files written, one-line errors, exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from tests.vision.test_calibration import room, samples, with_cup

from qorl.cli import main
from qorl.vision import NOT_SEEN, read_target, robust_cell


def _save(path: Path, image: np.ndarray) -> Path:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    assert cv2.imwrite(str(path), image)
    return path


def _sample_files(tmp_path: Path) -> tuple[list[str], list[str]]:
    frames, masks = samples()
    f = [str(_save(tmp_path / f"f{i}.png", x)) for i, x in enumerate(frames)]
    m = [str(_save(tmp_path / f"m{i}.png", x)) for i, x in enumerate(masks)]
    return f, m


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_calibrate_with_masks_writes_a_target(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames, masks = _sample_files(tmp_path)
    out = tmp_path / "cup.json"
    assert (
        main(["vision", "calibrate", *frames, "--mask", *masks, "--size", "--out", str(out)]) == 0
    )
    line = capsys.readouterr().out
    assert line.startswith(f"{out}: hue ") and "width per row 0." in line
    target = read_target(out)
    assert target.size is not None and target.samples["frames"] == 3
    frame, _ = with_cup(room(seed=5), 40, 100)
    assert robust_cell(frame, target) == 5 * 2 + 1
    assert robust_cell(room(seed=5), target) == NOT_SEEN


def test_calibrate_with_a_box(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frame, mask = with_cup(room(), 80, 90)
    path = _save(tmp_path / "f.png", frame)
    rows, cols = np.nonzero(mask)
    box = f"{cols.min() - 3},{rows.min() - 3},{np.ptp(cols) + 7},{np.ptp(rows) + 7}"
    out = tmp_path / "cup.json"
    assert main(["vision", "calibrate", str(path), "--box", box, "--out", str(out)]) == 0
    assert read_target(out).colour.hue_min > read_target(out).colour.hue_max  # red


def test_calibrate_refusals_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames, masks = _sample_files(tmp_path)
    out = tmp_path / "cup.json"
    empty = str(_save(tmp_path / "empty.png", np.zeros((120, 160), np.uint8)))
    err = _error(capsys, ["vision", "calibrate", frames[0], "--mask", empty, "--out", str(out)])
    assert f"'{frames[0]}': target not visible (0 marked pixels" in err
    red_room, cup = with_cup(room(), 80, 90)
    red_room[:, :] = (200, 30, 30)
    bad = str(_save(tmp_path / "red.png", red_room))
    cup_mask = str(_save(tmp_path / "cup.png", cup))
    err = _error(capsys, ["vision", "calibrate", bad, "--mask", cup_mask, "--out", str(out)])
    assert "of the background" in err
    not_image = tmp_path / "junk.png"
    not_image.write_text("not an image")
    err = _error(
        capsys, ["vision", "calibrate", str(not_image), "--box", "1,1,5,5", "--out", str(out)]
    )
    assert "cannot read image" in err and "junk.png" in err
    err = _error(capsys, ["vision", "calibrate", frames[0], "--mask", *masks, "--out", str(out)])
    assert "1 frames but 3 masks" in err
    err = _error(capsys, ["vision", "calibrate", frames[0], "--box", "1,2,3", "--out", str(out)])
    assert "--box must be x,y,w,h" in err
    err = _error(
        capsys, ["vision", "calibrate", frames[0], "--box", "150,0,30,10", "--out", str(out)]
    )
    assert "extends beyond" in err
    err = _error(
        capsys, ["vision", "calibrate", frames[0], "--mask", masks[0], "--size", "--out", str(out)]
    )
    assert "two or more distances" in err
    missing_dir = tmp_path / "nowhere" / "cup.json"
    err = _error(
        capsys, ["vision", "calibrate", frames[0], "--mask", masks[0], "--out", str(missing_dir)]
    )
    assert "does not exist" in err
    assert not out.exists()  # nothing half-written


def test_target_options_refuse_bad_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "qorl-vision-target", "version": 99}))
    err = _error(capsys, ["robot", "serve-sim", "--perception", "camera", "--target", str(bad)])
    assert "--target:" in err and "newer than this qorl reads" in err
    err = _error(capsys, ["robot", "serve-sim", "--target", str(bad)])
    assert "--target needs --perception camera" in err
    err = _error(
        capsys,
        [
            "learn",
            "--robot",
            "tcp://127.0.0.1:1",
            "--log",
            str(tmp_path / "run"),
            "--target",
            str(bad),
        ],
    )
    assert "--target:" in err


def test_exit_status_and_no_traceback_as_a_process(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "qorl",
            "vision",
            "calibrate",
            str(tmp_path / "none.png"),
            "--box",
            "0,0,4,4",
            "--out",
            str(tmp_path / "t.json"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"qorl vision: error: cannot read image '{tmp_path / 'none.png'}': no such file"
    ]


def test_serve_sim_options_give_the_env_the_target(tmp_path: Path) -> None:
    import argparse

    import gymnasium

    import qorl  # noqa: F401  (registers the env)
    from qorl.cli.robot import vision_options
    from qorl.envs.cupfinder.camera import vision_target
    from qorl.envs.cupfinder.params import CupFinderParams
    from qorl.vision import write_target

    path = tmp_path / "cup.json"
    target = vision_target(CupFinderParams())
    write_target(path, target)
    kwargs = vision_options(argparse.Namespace(perception="camera", target=path))
    env = gymnasium.make("qorl/CupFinder-v0", **kwargs)
    assert env.unwrapped.vision_target == target  # type: ignore[attr-defined]
    assert env.unwrapped.perception == "camera"  # type: ignore[attr-defined]
    env.reset(seed=0)
    env.close()
    assert vision_options(argparse.Namespace(perception=None, target=None)) == {}


def test_learn_records_the_target_and_a_resume_keeps_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.realtime._realtime_helpers import ThreadServer

    from qorl.envs.cupfinder import CupFinderEnv
    from qorl.envs.cupfinder.camera import vision_target
    from qorl.realtime.experience_log import ExperienceLog
    from qorl.vision import DetectionRules, VisionTarget, write_target

    target = vision_target(CupFinderEnv().params)
    path, other = tmp_path / "cup.json", tmp_path / "other.json"
    write_target(path, target)
    write_target(other, VisionTarget(rules=DetectionRules(min_fill=0.7), size=target.size))
    server = ThreadServer(CupFinderEnv(perception="camera", vision_target=target))
    try:
        log = tmp_path / "run"
        argv = ["learn", "--robot", server.address, "--log", str(log), "--progress", "none"]
        assert main([*argv, "--interactions", "3", "--target", str(path)]) == 0
        with ExperienceLog(log) as opened:
            meta = opened.meta()
        recorded = target.to_dict()
        del recorded["samples"]
        assert meta["vision_target"] == recorded
        capsys.readouterr()
        err = _error(capsys, [*argv, "--interactions", "5", "--resume", "--target", str(other)])
        assert "differs from the logged run's vision target" in err
        assert main([*argv, "--interactions", "5", "--resume", "--target", str(path)]) == 0
        with ExperienceLog(log) as opened:
            assert opened.count() == 5
    finally:
        server.stop()
