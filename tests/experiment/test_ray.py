"""--backend ray on a real local Ray instance (loopback, started and stopped by the fixture):
the same study gives the same runs as the local backend."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from cathlog.record.reader import read_steps
from tests.experiment.conftest import run, tiny

pytestmark = pytest.mark.slow


def steps(path: Path) -> pd.DataFrame:
    frame = read_steps(path)
    return frame[[c for c in frame.columns if c != "file"]].reset_index(drop=True)


def test_a_study_on_ray_gives_the_local_backends_results(ray_instance, tiny_study, tmp_path):
    root = tmp_path / "on-ray"
    ran = run(tiny(root, backend="ray", report=False))
    assert ran.result.ok, ran.result.failed
    assert sorted(ran.result.ran) == [
        "eval/renal/sac/seed0/arch",
        "eval/renal/sac/seed0/renal",
        "train/renal/sac/seed0",
    ]
    assert "backend ray, Ray" in ran.progress
    local = Path(tiny_study.config.out)
    for rel in (
        "train/renal/sac/seed0/train.mcap",
        "eval/renal/sac/seed0/renal/eval.mcap",
        "eval/renal/sac/seed0/arch/eval.mcap",
    ):
        pd.testing.assert_frame_equal(steps(root / rel), steps(local / rel))
    # the driver's Ray instance is the test's: the backend did not shut it down
    assert ray_instance.is_initialized()


def test_a_ray_node_that_cannot_see_the_study_folder_is_refused(ray_instance, tmp_path):
    from cathlog.experiment import build_plan
    from cathlog.experiment.backends import Job, RayBackend
    from cathlog.experiment.tasks import TaskCall, execute_task

    config = tiny(tmp_path / "nowhere", backend="ray")
    plan = build_plan(config)
    backend = RayBackend(execute_task)
    backend.start()
    try:
        task = plan.tasks[0]
        backend.submit(
            Job(task.id, 1, TaskCall(str(tmp_path / "nowhere"), task.to_dict(), plan.hash))
        )
        outcomes = []
        while not outcomes:
            outcomes = backend.wait(timeout=1.0)
    finally:
        backend.stop()
    (got,) = outcomes
    assert got.status == "error" and got.cathlog_error
    assert "no plan on host" in got.error and "shared filesystem" in got.error
    assert not (tmp_path / "nowhere").exists()  # nothing written
