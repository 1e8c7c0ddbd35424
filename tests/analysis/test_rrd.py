"""rerun exports: ``cathlog view`` of a real recording and the study overview, verified."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

from cathlog.analysis.rrd import export_episodes, export_study, study_blueprint
from cathlog.analysis.runs import load_runs
from cathlog.analysis.study import analyse
from cathlog.cli import main
from cathlog.record import reader

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """Two episodes of the expert demonstrator: frames, corrections, fuzzy steps, crossings."""
    from cathlog.record.session import RecordConfig, run

    out = tmp_path_factory.mktemp("rec")
    run(
        RecordConfig(policy="expert", episodes=2, out=str(out), seed=1, frames="raw"),
        progress=False,
    )
    return out / "run.mcap"


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)  # a logging mistake is an error, not a warning
    yield
    rr.set_strict_mode(False)


def _verify(path: Path) -> None:
    if RERUN is None:
        pytest.skip("the rerun CLI (rerun-sdk) is not installed")
    done = subprocess.run(
        [RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr


def _chunks(path: Path) -> dict[str, list[dict]]:
    """entity -> rows (column -> value), every chunk, without rerun's row ids."""
    out: dict[str, list[dict]] = defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        for row in chunk.to_record_batch().to_pylist():
            row.pop("rerun.controls.RowId", None)
            out[chunk.entity_path].append(row)
    return out


def test_view_holds_the_camera_overlays_series_lanes_and_events(recording, tmp_path):
    out = tmp_path / "all.rrd"
    result = export_episodes(recording, out)
    _verify(out)
    frames = list(reader.iter_frames(recording))
    assert result["frames"] == len(frames) and result["episodes"] == 2
    chunks = _chunks(out)
    for entity in (
        "/camera/image",
        "/camera/image/centerline",
        "/camera/image/tip_perceived",
        "/camera/image/tip_truth",
        "/camera/image/target",
        "/camera/image/bifurcations",
        "/camera/image/expert_target",
        "/series/reward/total",
        "/series/reward/progress",
        "/series/errors/fuzzy_e_trans_mm",
        "/series/errors/crossing_e_rot_px",
        "/series/D/perceived",
        "/series/D/expert_target",
        "/series/action/action_rotation",
        "/who_acted",
        "/fuzzy/membership_trans",
        "/fuzzy/rules",
        "/events",
    ):
        assert entity in chunks, entity
    images = [r for r in chunks["/camera/image"] if "EncodedImage:blob" in r]
    assert len(images) == len(frames)
    # the timelines, and nothing from the wall clock
    row = images[0]
    assert {"step", "episode", "sim_time"} <= set(row)
    assert not any("log_time" in k or "log_tick" in k for rows in chunks.values() for k in rows[0])
    steps = reader.read_steps(recording)
    states = [s for r in chunks["/who_acted"] for s in r["StateChange:state"]]
    assert states == steps["source"].tolist() and {"policy", "fuzzy"} <= set(states)
    texts = [t for r in chunks["/events"] for t in r["TextLog:text"]]
    corrections = reader.read_corrections(recording)
    assert sum("correction at" in t for t in texts) == len(corrections)
    assert sum("crossed" in t for t in texts) >= len(corrections)
    assert sum("reached the target" in t for t in texts) == 2
    fuzzy = reader.read_fuzzy(recording)
    rules = [r for r in chunks["/fuzzy/rules"] if "Tensor:data" in r]
    assert len(rules) == len(fuzzy)
    # sim time is a duration on the run clock, from the first reset
    sim = sorted(r["sim_time"] for r in images)
    assert sim[0].value == 0 and sim[-1].value == frames[-1].log_time_ns  # ns


def test_one_episode_and_the_same_data_each_time(recording, tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    export_episodes(recording, a, episodes=[1])
    export_episodes(recording, b, episodes=[1])
    _verify(a)
    chunks = _chunks(a)
    assert chunks == _chunks(b)
    episodes = {r["episode"] for rows in chunks.values() for r in rows if "episode" in r}
    assert episodes == {1}
    frames = [f for f in reader.iter_frames(recording, episode=1)]
    assert len([r for r in chunks["/camera/image"] if "EncodedImage:blob" in r]) == len(frames)
    raw = tmp_path / "raw.rrd"
    export_episodes(recording, raw, episodes=[1], jpeg_quality=0)
    pixels = [r["Image:buffer"] for r in _chunks(raw)["/camera/image"] if "Image:buffer" in r]
    np.testing.assert_array_equal(np.asarray(pixels[0][0], np.uint8), frames[0].image.ravel())


def test_view_verb_writes_beside_the_recording_and_refuses_bad_episodes(recording, capsys):
    assert main(["view", str(recording), "--episode", "0"]) == 0
    out = recording.with_name("run-episode00000.rrd")
    assert out.stat().st_size > 0 and out.with_name(out.name + ".json").exists()
    assert "-> " in capsys.readouterr().out
    assert main(["view", str(recording), "--episode", "7"]) == 2
    assert "no complete episode 7" in capsys.readouterr().err
    assert main(["view", str(recording), "--out", "x.png"]) == 2


def _views(container) -> list:
    """Every view under a blueprint container, depth first."""
    out = []
    for part in container.contents:
        out += _views(part) if isinstance(part, rrb.Container) else [part]
    return out


def test_study_rrd_has_a_tab_per_block_with_histograms_and_tests(study_dir, tmp_path):
    from cathlog.analysis import synthetic

    evals = tmp_path / "eval"
    for algorithm in ("sac", "sac-eil-gail"):
        synthetic.write_run(
            evals / f"{algorithm}.mcap", algorithm, 0, episodes=10, phantom="arch",
            kind="eval", train_phantom="renal",
        )  # fmt: skip
    study = analyse(load_runs([study_dir, evals]))
    out = export_study(study, tmp_path / "study.rrd")
    _verify(out)
    chunks = _chunks(out)
    train, evaluation = "train-renal", "eval-arch-from-renal"
    for algorithm in ("sac", "sac-eil", "sac-eil-gail"):
        assert f"/{train}/histogram/{algorithm}" in chunks
        assert f"/{train}/success/{algorithm}/mean" in chunks
        for seed in range(3):
            assert f"/{train}/success/{algorithm}/{seed}" in chunks
            assert f"/{train}/return/{algorithm}/{seed}" in chunks
    # evaluation runs are drawn apart from training, and have no return curve
    assert f"/{evaluation}/success/sac/0" in chunks
    assert not [e for e in chunks if e.startswith(f"/{evaluation}/return")]
    (bars,) = [r["BarChart:values"][0] for r in chunks[f"/{train}/histogram/sac"]]
    # every counted episode (successful, with a crossing error) once
    from cathlog.analysis.metrics import counted_errors

    sac = study.runs_of(study.blocks[0], "sac")
    counted = sum(len(counted_errors(r, study.config.metrics)) for r in sac)
    assert bars["shape"] == [30] and sum(bars["buffer"]) == counted > 0

    # one tab per block, training first; in each, one titled histogram per algorithm
    tabs = study_blueprint(study).root_container
    assert isinstance(tabs, rrb.Tabs)
    assert [tab.name for tab in tabs.contents] == [
        "Training in renal",
        "Evaluation in arch, trained on renal",
    ]
    views = {v.origin: v.name for v in _views(tabs.contents[0])}
    assert views[f"{train}/histogram/sac"] == f"sac, n={counted}"
    assert {f"{train}/success", f"{train}/return", f"{train}/tests"} <= set(views)
    assert {v.origin for v in _views(tabs.contents[1])} >= {f"{evaluation}/success"}

    # the tests, readable in the viewer: p, Holm, stars and effect sizes per comparison
    (doc,) = [r["TextDocument:text"][0] for r in chunks[f"/{train}/tests"]]
    assert "| Metric | Comparison | p | p (Holm) | Sig. | P(improvement) | Cliff's δ |" in doc
    tests = study.tests[(study.tests["section"] == "learning")]
    row = tests[(tests["metric"] == "success_rate") & (tests["other"] == "sac")].iloc[0]
    cells = f"| vs sac | {row.p:.4f} | {row.p_holm:.4f} | {row.stars} |"
    assert f"| Success rate (plain) {cells}" in doc
    assert "| Flanked success | Plain success |" in doc
