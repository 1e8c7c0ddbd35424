"""Per-run metrics: known answers for the Table I columns, flanking and convergence."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog.analysis.metrics import (
    MetricsConfig,
    convergence,
    flanked_success,
    rolling_success,
    run_metrics,
    trailing_success,
)
from cathlog.analysis.runs import find_recordings, load_run, load_runs
from cathlog.errors import ConfigError, RecordingError
from cathlog.record import schema as s
from tests.analysis.conftest import crossing, summary, write_summaries


def test_flanked_success_needs_its_neighbours():
    ok = np.array([1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1], bool)
    # flank 2: an episode counts when it and the 2 on each side succeeded
    assert flanked_success(ok, 2).astype(int).tolist() == [
        1,
        1,
        1,
        1,
        1,
        0,
        0,
        0,
        0,
        0,
        1,
        1,
        1,
        1,
        1,
    ]
    # strict edges: the first and last 2 episodes never count
    strict = flanked_success(ok, 2, "strict").astype(int).tolist()
    assert strict == [0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0]
    assert flanked_success(ok, 0).tolist() == ok.tolist()


def test_rolling_and_trailing_rates():
    ok = np.array([0, 1, 1, 0, 1], bool)
    assert rolling_success(ok, 2).tolist() == [0.5, 1.0, 0.5, 0.5]
    assert trailing_success(ok, 2).tolist() == [0.0, 0.5, 1.0, 0.5, 0.5]
    assert rolling_success(ok, 9).size == 0


def test_convergence_stays_first_and_censoring():
    ok = np.array([0] * 5 + [1] * 4 + [0] + [1] * 10, bool)
    # windows of 4: episodes 4-7 are the first at 0.75 and every later window is >= 0.75;
    # at 1.0 the first is 5-8, but 6-9 to 9-12 hold the failure at 9: it stays from 10 on
    assert convergence(ok, 4, 0.75, "first") == (4, True)
    assert convergence(ok, 4, 0.75, "stays") == (4, True)
    assert convergence(ok, 4, 1.0, "stays") == (10, True)
    assert convergence(ok, 4, 1.0, "first") == (5, True)
    # never: censored at the number of episodes
    assert convergence(np.zeros(30, bool), 4, 0.9) == (30, False)
    # falls back below the threshold at the end: not converged
    assert convergence(np.array([1] * 10 + [0] * 4, bool), 4, 0.9) == (14, False)
    assert convergence(np.ones(3, bool), 4, 0.9) == (3, False)  # shorter than a window


def test_table_i_columns_from_a_hand_made_run(tmp_path):
    path = write_summaries(
        tmp_path / "run.mcap",
        [
            summary(0, True, length=4, errors=[crossing(3.0, 1.0), crossing(5.0, 3.0)]),
            summary(1, False, length=20, errors=[crossing(50.0, 50.0)]),
            summary(2, True, length=6, errors=[crossing(2.0, 2.0)]),
            summary(3, True, length=8),
        ],
    )
    m = run_metrics(load_run([path]), MetricsConfig(flank=1))
    assert (m["episodes"], m["successes"]) == (4, 3)
    assert m["success_rate"] == 0.75
    # flank 1, truncated edges: 0 needs 1 (failed), 2 needs 1 and 3, 3 needs 2
    assert m["flanked_successes"] == 1 and m["flanked_success_rate"] == 0.25
    assert m["avg_steps"] == pytest.approx(38 / 4)
    assert m["avg_time_s"] == pytest.approx(2.0 * 38 / 4)
    # per successful episode: mean over its crossings of |e_trans| + |e_rot| px
    # episode 0: (4 + 8) / 2 = 6; episode 2: 4; episode 3 has none
    assert m["avg_error_px"] == pytest.approx(5.0)
    assert m["error_episodes"] == 2 and m["crossings"] == 4
    every = run_metrics(load_run([path]), MetricsConfig(error_episodes="all"))
    assert every["avg_error_px"] == pytest.approx((6.0 + 100.0 + 4.0) / 3)
    times = run_metrics(load_run([path]), MetricsConfig(time_episodes="success"))
    assert times["avg_time_s"] == pytest.approx(2.0 * 18 / 3)


def test_correction_errors_and_old_recordings_in_px(tmp_path):
    """Errors recorded before ``kind`` existed are corrections' final errors in mm and deg:
    their px follow from the camera's scale and the paper's E <-> e map."""
    old = s.BifurcationError("aorta@27.2mm", e_trans_mm=1.163, e_rot_deg=9.0)
    path = write_summaries(tmp_path / "run.mcap", [summary(0, True, errors=[old])])
    run = load_run([path])
    (row,) = run.errors.to_dict("records")
    assert row["kind"] == s.ERROR_CORRECTION
    assert row["e_trans_px"] == pytest.approx(10.0)  # 0.1163 mm/px
    d_max_px = 12.0 * (1 - np.cos(np.radians(35))) / np.radians(35) / 0.1163
    assert row["e_rot_px"] == pytest.approx(9.0 * d_max_px / 90.0)
    assert np.isnan(run_metrics(run, MetricsConfig())["avg_error_px"])  # no crossing measured
    corrections = run_metrics(run, MetricsConfig(error_source="correction"))
    assert corrections["avg_error_px"] == pytest.approx(10.0 + 9.0 * d_max_px / 90.0)


def test_run_record_groups_and_split_runs_are_one_run(tmp_path):
    from cathlog.record.writer import Recorder

    run = {
        "kind": "eval",
        "algorithm": "sac",
        "seed": 4,
        "phantom": "arch",
        "train_phantom": "renal",
    }
    with Recorder(tmp_path / "split", run=run, episodes_per_file=2, background=False) as rec:
        for e in range(5):
            rec.end_episode(summary(e, e % 2 == 0))
    write_summaries(tmp_path / "other.mcap", [summary(0, True)], algorithm="td3")
    groups = find_recordings([tmp_path])
    assert sorted(len(g) for g in groups) == [1, 3]
    runs = {r.algorithm: r for r in load_runs([tmp_path])}
    sac = runs["sac"]
    assert (sac.kind, sac.phantom, sac.train_phantom, sac.seed) == ("eval", "arch", "renal", "4")
    assert len(sac.episodes) == 5 and len(sac.files) == 3
    assert all(len(f.sha256) == 64 for f in sac.files)


def test_bad_inputs_are_one_clear_error(tmp_path):
    with pytest.raises(RecordingError, match=r"holds no \.mcap recording"):
        load_runs([tmp_path])
    good = write_summaries(tmp_path / "run.mcap", [summary(0, True), summary(1, False)])
    cut = tmp_path / "cut" / "run.mcap"
    cut.parent.mkdir()
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(RecordingError, match="cathlog recover"):
        load_runs([cut.parent])
    with pytest.raises(RecordingError, match="does not exist"):
        load_runs([tmp_path / "nope"])
    with pytest.raises(ConfigError, match="--convergence-threshold"):
        MetricsConfig(threshold=1.5)
    with pytest.raises(ConfigError, match="--error-source"):
        MetricsConfig(error_source="guess")
