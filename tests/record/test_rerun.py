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
