"""Study markers and summaries are untrusted: corrupt, forged, oversized or special files mark
nothing as finished, so the run (or the report) is redone."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

from cathlog import untrusted
from cathlog.errors import ExperimentError
from cathlog.experiment.plan import PLAN_FILE, Task, read_plan
from cathlog.experiment.summary import REPORT_MARKER, _report_marker
from cathlog.experiment.tasks import MARKER, OUTPUTS, is_done, read_marker

PLAN = "abc123"


def _finished(root, kind="train"):
    task = Task(id=f"{kind}/seed0", kind=kind, config={})
    folder = root / task.id
    for name in OUTPUTS[kind]:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"ok": True}) if path.suffix == ".json" else "bytes")
    (folder / MARKER).write_text(json.dumps({"task": task.id, "plan": PLAN}))
    return task, folder


def test_a_finished_run_is_done(tmp_path):
    task, _ = _finished(tmp_path)
    assert is_done(tmp_path, task, PLAN) and read_marker(tmp_path, task)["plan"] == PLAN


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_text('{"episodes": 30, "success'),  # cut off
        lambda p: p.write_text("[1, 2]"),  # JSON, but not an object
        lambda p: p.write_text("[" * 10_000 + "]" * 10_000),  # deep
        lambda p: p.write_bytes(b"\xff\xfe{}"),  # not UTF-8
        lambda p: (p.unlink(), os.mkfifo(p)),  # a FIFO: reading would hang
        lambda p: (p.unlink(), p.symlink_to("/dev/zero")),  # a device: reading would not end
    ],
)
@pytest.mark.parametrize("name", ["summary.json", MARKER])
def test_a_corrupt_summary_or_marker_redoes_the_run(tmp_path, damage, name):
    task, folder = _finished(tmp_path)
    damage(folder / name)
    assert not is_done(tmp_path, task, PLAN)


def test_a_marker_of_the_wrong_shape_is_not_trusted(tmp_path):
    task, folder = _finished(tmp_path, "eval")
    (folder / MARKER).write_text(json.dumps(["task", task.id]))
    assert not is_done(tmp_path, task, PLAN) and read_marker(tmp_path, task) == {}
    with untrusted.using(untrusted.Limits(json_bytes=10)):
        (folder / MARKER).write_text(json.dumps({"task": task.id, "plan": PLAN}))
        assert not is_done(tmp_path, task, PLAN)  # over the size limit: proves nothing
    assert is_done(tmp_path, task, PLAN)


def test_a_forged_report_marker_redoes_the_report(tmp_path):
    marker = tmp_path / REPORT_MARKER
    marker.write_text(json.dumps({"digest": "d", "files": 5, "report": "r.html"}))
    assert _report_marker(marker) == {"files": []}
    marker.write_text(json.dumps({"digest": "d", "files": ["a"], "report": ["x"]}))
    assert _report_marker(marker) == {"files": []}
    marker.write_text(json.dumps({"digest": "d", "files": ["a"], "rrd": [], "report": "r"}))
    assert _report_marker(marker)["digest"] == "d"


def test_a_deep_plan_is_one_clear_error(tmp_path):
    (tmp_path / PLAN_FILE).write_text("[" * 100_000)
    with pytest.raises(ExperimentError, match=r"not a readable study plan.*JSON nesting"):
        read_plan(tmp_path)


def test_a_study_task_carries_the_limits_in_force_to_its_worker(tmp_path, monkeypatch):
    # --limit on `cathlog experiment` reaches workers started fresh (spawn, Ray): the call
    # carries the limits, and the worker puts them in force before it reads anything
    import pickle

    from cathlog.experiment import tasks

    raised = dataclasses.replace(untrusted.Limits(), vessels=12_345)
    with untrusted.using(raised):
        call = tasks.TaskCall(str(tmp_path), {"id": "x"}, "hash")
    assert pickle.loads(pickle.dumps(call)).limits.vessels == 12_345
    seen = {}

    def stop(root, plan_hash):  # the first thing the task does after the limits are set
        seen["vessels"] = untrusted.limits().vessels
        raise RuntimeError("stop here")

    monkeypatch.setattr(tasks, "check_reachable", stop)
    monkeypatch.setattr(tasks.Task, "from_dict", staticmethod(lambda d: d))
    with untrusted.using(untrusted.Limits()), pytest.raises(RuntimeError, match="stop here"):
        tasks.execute_task(call)
    assert seen["vessels"] == 12_345
