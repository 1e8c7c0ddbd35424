"""rerun's own MCAP tools accept a recording and see its images and step fields."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.record.conftest import STEPS, frame, record

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
pytestmark = pytest.mark.skipif(RERUN is None, reason="the rerun CLI (rerun-sdk) is not installed")


def _run(*args: str) -> str:
    done = subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_rerun_mcap_check_finds_no_issue(tmp_path):
    path = record(tmp_path / "run.mcap", episodes=2)
    out = _run("mcap", "check", "--full", str(path))
    rows = [line.split() for line in out.splitlines() if line.startswith(("ok", "warn", "err"))]
    assert len(rows) == 9 and all(r[0] == "ok" and r[-1] == "—" for r in rows), out


def test_rerun_mcap_convert_holds_images_and_step_fields(tmp_path):
    import rerun as rr

    path = record(tmp_path / "run.mcap", episodes=2)
    rrd = tmp_path / "run.rrd"
    _run("mcap", "convert", str(path), "-o", str(rrd))
    _run("rrd", "verify", str(rrd))
    images, steps = [], []
    for chunk in rr.chunk.RrdReader(rrd).stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/camera/image" and "Image:buffer" in batch.schema.names:
            images += [np.asarray(b[0], np.uint8) for b in batch.column("Image:buffer").to_pylist()]
        if chunk.entity_path == "/step" and "cathlog.v1.Step:message" in batch.schema.names:
            steps += [m[0] for m in batch.column("cathlog.v1.Step:message").to_pylist()]
    assert len(images) == 2 * (STEPS + 1)
    np.testing.assert_array_equal(images[0], frame(0, 0).ravel())
    assert len(steps) == 2 * STEPS
    step = next(m for m in steps if m["episode"] == 1 and m["step"] == 3)
    assert step["source"] == "expert" and step["is_intervention"] is True
    assert step["action"] == [0.5, -0.25]
    assert {t["name"] for t in step["reward_terms"]} >= {"progress", "failure"}


@pytest.mark.parametrize(
    ("fmt", "component"),
    [("jpeg", "EncodedImage:blob"), ("png", "EncodedImage:blob"), ("video", "VideoStream:sample")],
)
def test_compressed_frames_pass_the_check_and_convert_to_rerun_images(tmp_path, fmt, component):
    import cv2
    import rerun as rr

    from cathlog.record.frames import FrameConfig

    path = record(tmp_path / "run.mcap", episodes=2, frames=FrameConfig(format=fmt))
    out = _run("mcap", "check", "--full", str(path))
    rows = [line.split() for line in out.splitlines() if line.startswith(("ok", "warn", "err"))]
    assert len(rows) == 9 and all(r[0] == "ok" and r[-1] == "—" for r in rows), out
    rrd = tmp_path / "run.rrd"
    _run("mcap", "convert", str(path), "-o", str(rrd))
    _run("rrd", "verify", str(rrd))
    samples = []
    for chunk in rr.chunk.RrdReader(rrd).stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/camera/image" and component in batch.schema.names:
            samples += [
                bytes(np.asarray(b[0], np.uint8)) for b in batch.column(component).to_pylist()
            ]
    assert len(samples) == 2 * (STEPS + 1)
    if fmt == "png":  # the image rerun shows is the frame, pixel for pixel
        shown = cv2.imdecode(np.frombuffer(samples[0], np.uint8), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(shown, frame(0, 0))
    if fmt == "video":  # H.264 access units, the first an IDR frame with its SPS
        assert samples[0].startswith(b"\x00\x00\x00\x01") and b"\x00\x00\x01\x65" in samples[0]
