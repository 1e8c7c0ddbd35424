"""A tiny study end to end on the local backend; resuming, interrupting, a killed worker."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import threading
from pathlib import Path

import pandas as pd
import pytest

from cathlog.analysis import load_runs
from cathlog.experiment import is_done, read_plan
from cathlog.record.reader import read_episodes, read_info, read_steps
from tests.experiment import standins
from tests.experiment.conftest import TINY_ENV, run, tiny
from tests.testpoints import Hold


def steps(path: Path) -> pd.DataFrame:
    frame = read_steps(path)
    return frame[[c for c in frame.columns if c != "file"]].reset_index(drop=True)


def test_a_tiny_study_runs_end_to_end(tiny_study):
    root = Path(tiny_study.config.out)
    result = tiny_study.result
    plan, recorded = read_plan(root)
    assert recorded == plan.hash and result.ok and not result.kept
    assert sorted(result.ran) == sorted(t.id for t in plan.tasks)
    # every run's folder is named from the plan and complete
    for task in plan.tasks:
        assert is_done(root, task, plan.hash), task.id
    # the demonstrations, their dataset, every training episode, every evaluation, read back
    assert read_episodes(root / "expert" / "run.mcap")["success"].all()
    meta = json.loads((root / "dataset" / "meta" / "cathlog.json").read_text())
    assert meta["sources"][0]["run"]["policy"] == "expert"
    for algo in ("sac", "sac-eil-gail"):
        rec = root / "train" / "renal" / algo / "seed0" / "train.mcap"
        assert list(read_episodes(rec)["episode"]) == [0, 1, 2, 3]
        assert read_info(rec).metadata["run"]["algorithm"] == algo
        for phantom in ("renal", "arch"):
            ev = root / "eval" / "renal" / algo / "seed0" / phantom / "eval.mcap"
            run_record = read_info(ev).metadata["run"]
            assert run_record["kind"] == "eval" and run_record["phantom"] == phantom
            assert len(read_episodes(ev)) == 2
            # evaluations keep no camera frames by default (the study's disk budget)
            assert read_info(ev).metadata["frames"]["format"] == "none"
        # training keeps FrameConfig.TRAINING frames every state
        assert read_info(rec).metadata["frames"]["format"] == "jpeg"
    corrected = read_steps(root / "train" / "renal" / "sac-eil-gail" / "seed0" / "train.mcap")
    assert corrected["is_intervention"].any()  # the expert corrected in the EIL run
    # the report reads the study's 6 runs (2 training, 4 evaluations), not the demonstrations
    assert result.report == root / "report" / "report.html" and result.report.stat().st_size
    runs = pd.read_csv(root / "report" / "runs.csv")
    assert len(runs) == 6 and set(runs["algorithm"]) == {"sac", "sac-eil-gail"}
    names = sorted(p.name for p in result.rrd)
    assert names == ["expert.rrd", "sac-eil-gail-seed0.rrd", "sac-seed0.rrd", "study.rrd"]
    assert all(p.stat().st_size > 1000 for p in result.rrd)
    # each algorithm's view holds its run's last view_episodes episodes (here all 4 of 4)
    assert tiny_study.config.view_episodes == 30
    assert load_runs([root / "train"])  # the tree holds complete recordings only


def test_the_study_ends_with_the_results_the_paths_and_its_size(tiny_study):
    root = Path(tiny_study.config.out)
    text = tiny_study.summary
    assert "8/8 runs finished (8 now, 0 kept from before)" in text
    assert "## Training in renal" in text and "## Evaluation in arch, trained on renal" in text
    assert "| sac-eil-gail | 1 | 4 |" in text
    assert f"report:  {root / 'report' / 'report.html'}" in text
    assert f"rerun {root / 'views' / 'expert.rrd'}" in text
    assert f"rerun {root / 'report' / 'study.rrd'}" in text
    disk = next(line for line in text.splitlines() if line.startswith("disk:"))
    assert f"in {root} (expert" in disk and "MB" in disk
    assert tiny_study.result.bytes == sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def test_progress_reads_well_in_a_ci_log(tiny_study):
    log = tiny_study.progress
    assert "\r" not in log  # plain lines, no carriage-return updates
    assert "cathlog experiment: 8 runs in" in log
    assert "runs=8/8 done running=0 left=0" in log
    assert "done train/renal/sac-eil-gail/seed0: training success" in log
    assert re.search(r"training success \d+%, last 4 \d+%", log)  # 4 episodes, not "50"
    assert "ep (100%)" in log


def test_a_finished_study_is_skipped_and_a_lost_run_redone_the_same(tiny_study, tmp_path):
    root = tmp_path / "tiny"
    shutil.copytree(tiny_study.config.out, root)
    again = run(tiny(root, algos=("sac", "sac-eil-gail"), expert_frame_every=1, views=True))
    assert again.result.ok and not again.result.ran and len(again.result.kept) == 8
    assert "report and views up to date" in again.progress
    report_written = (root / "report" / "report.html").stat().st_mtime_ns
    assert "| sac-eil-gail | 1 | 4 |" in again.summary  # the results, printed again
    # a run without its marker (as if interrupted) is redone from scratch, and only it
    victim = root / "train" / "renal" / "sac" / "seed0"
    before = steps(victim / "train.mcap")
    (victim / "experiment-task.json").unlink()
    (victim / "leftover.partial").write_text("half a run")
    third = run(tiny(root, algos=("sac", "sac-eil-gail"), expert_frame_every=1, views=True))
    assert third.result.ran == ["train/renal/sac/seed0"]
    assert not (victim / "leftover.partial").exists()
    pd.testing.assert_frame_equal(steps(victim / "train.mcap"), before)  # same seed, same run
    # a run was redone, so the report is written again from what is there now
    assert "report of 6 runs" in third.progress
    assert (root / "report" / "report.html").stat().st_mtime_ns > report_written


def test_ctrl_c_keeps_finished_runs_and_a_rerun_resumes(tmp_path, monkeypatch):
    root = tmp_path / "study"
    config = tiny(root, workers=1, eval_phantoms=("renal",), report=False)
    train = root / "train" / "renal" / "sac" / "seed0"
    evaluation = root / "eval" / "renal" / "sac" / "seed0" / "renal"

    hold = Hold(tmp_path, "experiment.eval-started")
    monkeypatch.setenv(*next(iter(hold.env.items())))  # the spawned workers inherit it

    def interrupt_once_evaluating():
        hold.wait()  # the worker is inside the evaluation, held there
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_once_evaluating, daemon=True).start()
    with pytest.raises(KeyboardInterrupt):
        run(config, task_fn=standins.held_evals)
    status = json.loads((root / "status.json").read_text())
    assert status["tasks"]["train/renal/sac/seed0"]["state"] == "done"
    assert status["tasks"]["eval/renal/sac/seed0/renal"]["state"] == "waiting"
    assert (train / "experiment-task.json").exists() and not evaluation.exists()
    recorded = steps(train / "train.mcap")
    resumed = run(config)
    assert resumed.result.kept == ["train/renal/sac/seed0"]
    assert resumed.result.ran == ["eval/renal/sac/seed0/renal"] and resumed.result.ok
    pd.testing.assert_frame_equal(steps(train / "train.mcap"), recorded)  # kept, not redone


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_retried_from_scratch(tiny_study, tmp_path, monkeypatch):
    root = tmp_path / "study"
    config = tiny(root, workers=1, eval_episodes=0, retries=1, report=False)
    folder = root / "train" / "renal" / "sac" / "seed0"
    killed: dict[str, object] = {}
    hold = Hold(tmp_path, "train.episode-ended")
    monkeypatch.setenv(*next(iter(hold.env.items())))  # the spawned workers inherit it

    def kill_it_while_training():
        hold.wait()  # the worker has trained one episode and is held there
        killed["unfinished"] = not (folder / "experiment-task.json").exists()
        killed["pid"] = hold.pid
        os.kill(hold.pid, signal.SIGKILL)

    watcher = threading.Thread(target=kill_it_while_training, daemon=True)
    watcher.start()
    ran = run(config, task_fn=standins.held_first_training)
    watcher.join(60)
    assert killed.get("unfinished") is True, killed
    assert ran.result.ok and ran.result.retried == {"train/renal/sac/seed0": 2}
    assert "killed by SIGKILL during attempt 1; redone from scratch" in ran.progress
    marker = json.loads((folder / "experiment-task.json").read_text())
    assert marker["attempt"] == 2 and marker["pid"] != killed["pid"]
    # the retried run is whole: the same recording as the uninterrupted one of tiny_study
    reference = Path(tiny_study.config.out) / "train" / "renal" / "sac" / "seed0" / "train.mcap"
    pd.testing.assert_frame_equal(steps(folder / "train.mcap"), steps(reference))


def test_a_run_that_fails_for_good_moves_out_and_the_others_finish(tmp_path):
    root = tmp_path / "study"
    config = tiny(root, algos=("sac", "sac-eil"), eval_episodes=0, retries=0)
    ran = run(config, task_fn=standins.die_on_sac_eil)
    result = ran.result
    assert result.failed == {
        "train/renal/sac-eil/seed0": "worker pid "
        + result.failed["train/renal/sac-eil/seed0"].split()[2]
        + " killed by SIGKILL (attempt 1 of 1)"
    }
    assert result.ran == ["train/renal/sac/seed0"] and not result.ok
    assert not (root / "train" / "renal" / "sac-eil" / "seed0").exists()  # never half-written
    assert (root / "failed" / "train__renal__sac-eil__seed0" / "attempt1").is_dir()
    assert "FAILED train/renal/sac-eil/seed0" in ran.progress
    assert "failed: train/renal/sac-eil/seed0" in ran.summary
    runs = pd.read_csv(root / "report" / "runs.csv")
    assert list(runs["algorithm"]) == ["sac"]  # the report shows what finished


def test_a_study_on_the_route_observation_trains_gail_on_route_demonstrations(tmp_path):
    # --env-set observation=route: the demonstrations, the dataset and the GAIL runs all
    # observe the route fields (the worker checks the dataset against the run's env)
    config = tiny(
        tmp_path / "route",
        algos=("sac-gail",),
        episodes=2,
        eval_episodes=0,
        env_set=(*TINY_ENV, "observation=route"),
        report=False,
    )
    result = run(config).result
    assert result.ok and not result.failed
    meta = json.loads((tmp_path / "route" / "dataset" / "meta" / "cathlog.json").read_text())
    assert meta["obs_version"] == "route"
    steps = read_steps(tmp_path / "route" / "train" / "renal" / "sac-gail" / "seed0" / "train.mcap")
    assert "observation.route_turn_cos" in steps.columns
