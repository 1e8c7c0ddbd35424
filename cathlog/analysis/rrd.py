"""rerun exports: one recording's episodes as an .rrd with a blueprint, and a study's overview.

:func:`export_episodes` (``cathlog view``) writes, for every exported episode:

* ``camera/image``: the camera frame (read with :func:`cathlog.record.reader.iter_frames`,
  JPEG-compressed unless ``jpeg_quality=0``), with overlays as its children: the perceived
  centerline, the perceived tip (and heading) and the true tip, the target, the phantom's
  bifurcations, and the expert's target tip during a correction;
* ``series/...``: time series of the reward and its terms, the errors (the fuzzy loop's
  e_trans / e_rot per iteration, the deviation from the expert pose at each crossing), the
  bend offset D (perceived, true, the expert's target), the actions (executed and proposed)
  and the distance to the target;
* ``who_acted``: a state lane (policy / expert / fuzzy) per step;
* ``fuzzy/...``: the memberships of each input's sets (bar charts) and the 5x5 rule
  activations (a tensor) at each correction iteration;
* ``events``: a text log of corrections, crossings, perception failures, terminations and the
  recording's ``/log`` messages.

Timelines: ``step`` (the states of the exported episodes in order: state k of an episode of
L steps is step offset + k, k = 0..L), ``episode`` and ``sim_time`` (simulation time as a
duration, the run clock from the first exported episode's reset). No wall-clock timeline is
written (``log_time`` off, the recording's start time fixed at 0), so an export holds the
same data each time; rerun's row ids are its own and differ between files.

:func:`export_study` (``cathlog report``) writes one tab per block of the report (training
first, then each evaluation): each run's success rate and return over the episodes, the
errors at bifurcations, one error histogram per algorithm (shared bins, titled with the
algorithm and its episode count) and Table I with the block's tests (p, Holm-adjusted p,
stars, effect sizes) as a markdown document.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from cathlog.constants import REWARD_TERMS, SOURCE_EXPERT, SOURCE_FUZZY, SOURCE_POLICY
from cathlog.errors import PhantomError, RecordingError
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.sim.phantom import parse_phantom

APP_ID = "cathlog"
SOURCE_COLORS = {
    SOURCE_POLICY: (80, 140, 230),
    SOURCE_EXPERT: (40, 170, 90),
    SOURCE_FUZZY: (230, 120, 40),
}
HEADING_PX = 40.0  # length of the drawn heading arrows, px


# rerun's batcher also cuts chunks on a 200 ms tick, so how rows were grouped into chunks
# depended on the machine's load; a file sink needs no latency: chunks by size only
BATCHER = rr.ChunkBatcherConfig(flush_tick=timedelta(days=1), flush_num_bytes=1 << 20)


def _stream(recording_id: str, path: Path, blueprint: rrb.Blueprint) -> rr.RecordingStream:
    # no automatic properties: they carry the wall-clock start time
    rec = rr.RecordingStream(
        APP_ID, recording_id=recording_id, send_properties=False, batcher_config=BATCHER
    )
    rec.save(path, default_blueprint=blueprint)
    rec.set_log_time_enabled(False)  # no wall clock in the file
    rec.set_log_tick_enabled(False)
    rec.send_recording_start_time_nanos(0)
    return rec


# --- what one recording holds ----------------------------------------------------------------
class _Tables:
    """Every table of the exported files, restricted to the exported episodes."""

    def __init__(self, files: list[Path], episodes: Iterable[int] | None):
        self.files = files
        summaries = reader.read_episodes(files)
        if summaries.empty:
            raise RecordingError(
                f"recording {files[0]} holds no complete episode; `cathlog recover "
                f"{files[0]}` keeps what a cut-off run finished"
            )
        if episodes is not None:
            wanted = list(episodes)
            missing = sorted(set(wanted) - set(summaries["episode"]))
            if missing:
                have = summaries["episode"]
                raise RecordingError(
                    f"recording {files[0]} has no complete episode {missing[0]}; it has "
                    f"episodes {int(have.min())}-{int(have.max())} (--episode)"
                )
            summaries = summaries[summaries["episode"].isin(wanted)]
        self.summaries = summaries.sort_values("episode").reset_index(drop=True)
        keep = set(self.summaries["episode"])

        def only(frame: pd.DataFrame) -> pd.DataFrame:
            if frame.empty:
                return frame
            return frame[frame["episode"].isin(keep)].reset_index(drop=True)

        self.steps = only(reader.read_steps(files))
        self.perception = only(reader.read_perception(files))
        self.corrections = only(reader.read_corrections(files))
        self.fuzzy = only(reader.read_fuzzy(files))
        self.logs = reader.read_logs(files)
        # the global step of state 0 of each episode, and its reset on the run clock
        lengths = self.summaries.set_index("episode")["length"]
        self.offset = (lengths + 1).cumsum().shift(fill_value=0).astype(int).to_dict()
        first = self.steps[self.steps["step"] == 0].set_index("episode")
        start = first["log_time_ns"] - (first["sim_time_s"] * 1e9).round().astype("int64")
        self.start_ns = start.to_dict()
        self.t0 = int(min(self.start_ns.values())) if self.start_ns else 0

    def times(self, episode, step, log_time_ns) -> list[rr.TimeColumn]:
        """The three timelines of rows given by arrays of episode, step and log time."""
        episode = np.asarray(episode, np.int64)
        step = np.asarray(step, np.int64) + np.array([self.offset[e] for e in episode], np.int64)
        t = (np.asarray(log_time_ns, np.int64) - self.t0) / 1e9
        return [
            rr.TimeColumn("step", sequence=step),
            rr.TimeColumn("episode", sequence=episode),
            rr.TimeColumn("sim_time", duration=t),
        ]

    def set_time(self, rec: rr.RecordingStream, episode: int, step: int, log_time_ns: int):
        rec.set_time("step", sequence=self.offset[episode] + step)
        rec.set_time("episode", sequence=episode)
        rec.set_time("sim_time", duration=(log_time_ns - self.t0) / 1e9)


def _phantom_points(info: reader.RecordingInfo) -> tuple[np.ndarray, np.ndarray] | None:
    """(target px (2,), bifurcations px (K, 2)) from the attached phantom, or None."""
    name = info.metadata.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_FILE, "")
    if not name or name not in info.attachments:
        return None
    try:
        phantom = parse_phantom(reader.read_attachment(info.path, name).decode(), name)
    except (PhantomError, UnicodeDecodeError):
        return None
    spec = phantom.camera
    camera = info.config.get("env", {}).get("camera", {})
    if camera.get("width_px") and camera.get("height_px"):
        spec = spec.scaled(int(camera["width_px"]), int(camera["height_px"]))
    return spec.to_px(phantom.target_point), spec.to_px(phantom.bifurcation_points())


# --- the episode export ----------------------------------------------------------------------
def episode_blueprint() -> rrb.Blueprint:
    fuzzy = rrb.Horizontal(
        rrb.BarChartView(origin="fuzzy/membership_trans", name="memberships: e_trans"),
        rrb.BarChartView(origin="fuzzy/membership_rot", name="memberships: e_rot"),
        rrb.TensorView(origin="fuzzy/rules", name="rule activations (trans x rot)"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", name="camera"),
                rrb.StateTimelineView(origin="who_acted", name="who acted"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[6, 1, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="series/reward", name="reward and its terms"),
                rrb.TimeSeriesView(origin="series/errors", name="errors (mm, deg, px)"),
                rrb.TimeSeriesView(origin="series/D", name="bend offset D (px)"),
                rrb.TimeSeriesView(origin="series/action", name="actions"),
                rrb.TimeSeriesView(
                    origin="series/target_distance_mm", name="distance to target (mm)"
                ),
                fuzzy,
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),  # the scrubber bar, not the streams
        collapse_panels=True,
    )


def _static(rec: rr.RecordingStream, info: reader.RecordingInfo) -> None:
    points = _phantom_points(info)
    if points is not None:
        target, bifurcations = points
        rec.log(
            "camera/image/target",
            rr.Points2D([target], radii=8.0, colors=[(220, 40, 40)], labels=["target"]),
            static=True,
        )
        rec.log(
            "camera/image/bifurcations",
            rr.Points2D(bifurcations, radii=6.0, colors=[(250, 200, 0)]),
            static=True,
        )
    lines = {
        "series/reward/total": ("reward", (235, 235, 235)),
        "series/errors/fuzzy_e_trans_mm": ("fuzzy e_trans (mm)", (200, 60, 60)),
        "series/errors/fuzzy_e_rot_deg": ("fuzzy e_rot (deg)", (60, 60, 200)),
        "series/D/perceived": ("D perceived", (80, 140, 230)),
        "series/D/true": ("D true", (235, 235, 235)),
    }
    for entity, (name, color) in lines.items():
        rec.log(entity, rr.SeriesLines(names=name, colors=[color]), static=True)
    points = {  # one value per event: points, not lines
        "series/errors/crossing_e_trans_px": ("crossing e_trans (px)", (230, 120, 40), "circle"),
        "series/errors/crossing_e_rot_px": ("crossing e_rot (px)", (40, 170, 90), "circle"),
        "series/D/expert_target": ("D expert target", (220, 40, 40), "diamond"),
    }
    for entity, (name, color, marker) in points.items():
        rec.log(
            entity,
            rr.SeriesPoints(names=name, colors=[color], markers=marker, marker_sizes=5.0),
            static=True,
        )
    for k, name in enumerate(("membership_trans", "membership_rot")):
        color = (200, 60, 60) if k == 0 else (60, 60, 200)
        rec.log(f"fuzzy/{name}", rr.BarChart(np.zeros(5), color=color), static=True)


def _floats(column: pd.Series) -> np.ndarray:
    return column.to_numpy(np.float64)


def _series(rec: rr.RecordingStream, t: _Tables) -> None:
    steps = t.steps
    if not steps.empty:
        idx = t.times(steps["episode"], steps["step"], steps["log_time_ns"])
        rec.send_columns(
            "series/reward/total", idx, rr.Scalars.columns(scalars=_floats(steps["reward"]))
        )
        for term in REWARD_TERMS:
            if f"reward_{term}" in steps:
                rec.send_columns(
                    f"series/reward/{term}",
                    idx,
                    rr.Scalars.columns(scalars=_floats(steps[f"reward_{term}"])),
                )
        for column in [c for c in steps.columns if c.startswith(("action.", "policy_action."))]:
            rec.send_columns(
                f"series/action/{column.replace('.', '_')}",
                idx,
                rr.Scalars.columns(scalars=_floats(steps[column])),
            )
        rec.send_columns(
            "series/target_distance_mm",
            idx,
            rr.Scalars.columns(scalars=_floats(steps["target_distance_mm"])),
        )
        rec.send_columns(
            "who_acted", idx, rr.StateChange.columns(state=steps["source"].astype(str).tolist())
        )
    p = t.perception
    if not p.empty:
        idx = t.times(p["episode"], p["step"], p["log_time_ns"])
        for name, column in (
            ("perceived", "perceived.bend_offset_px"),
            ("true", "truth.bend_offset_px"),
        ):
            rec.send_columns(
                f"series/D/{name}", idx, rr.Scalars.columns(scalars=_floats(p[column]))
            )
    c = t.corrections
    if not c.empty:
        idx = t.times(c["episode"], c["step"], c["log_time_ns"])
        rec.send_columns(
            "series/D/expert_target",
            idx,
            rr.Scalars.columns(scalars=_floats(c["target.bend_offset_px"])),
        )
    f = t.fuzzy
    if not f.empty:
        idx = t.times(f["episode"], f["step"], f["log_time_ns"])
        for name in ("e_trans_mm", "e_rot_deg"):
            rec.send_columns(
                f"series/errors/fuzzy_{name}", idx, rr.Scalars.columns(scalars=_floats(f[name]))
            )
    crossings = _crossings(t)
    if not crossings.empty:
        idx = t.times(crossings["episode"], crossings["step"], crossings["log_time_ns"])
        for name in ("e_trans_px", "e_rot_px"):
            rec.send_columns(
                f"series/errors/crossing_{name}",
                idx,
                rr.Scalars.columns(scalars=_floats(crossings[name])),
            )


def _crossings(t: _Tables) -> pd.DataFrame:
    rows = []
    for summary in t.summaries.itertuples():
        start = t.start_ns.get(summary.episode, 0)
        for e in summary.bifurcation_errors:
            rows.append(
                {
                    "episode": summary.episode,
                    "step": e["step"],
                    "log_time_ns": start + round(e["sim_time_s"] * 1e9),
                    **{k: e[k] for k in ("kind", "bifurcation", "entered", "daughter", "intended")},
                    "e_trans_px": e["e_trans_px"],
                    "e_rot_px": e["e_rot_px"],
                }
            )
    frame = pd.DataFrame(rows)
    return frame[frame["kind"] == s.ERROR_CROSSING] if len(frame) else frame


def _fuzzy(rec: rr.RecordingStream, t: _Tables) -> None:
    sets = list(s.FUZZY_SETS)
    for row in t.fuzzy.to_dict("records"):
        t.set_time(rec, row["episode"], row["step"], row["log_time_ns"])
        trans = [row[f"membership_trans.{k}"] for k in sets]
        rot = [row[f"membership_rot.{k}"] for k in sets]
        rules = np.array([row[f"rule_activation.{a}_{b}"] for a in sets for b in sets]).reshape(
            5, 5
        )
        rec.log("fuzzy/membership_trans", rr.BarChart(trans, abscissa=np.arange(5)))
        rec.log("fuzzy/membership_rot", rr.BarChart(rot, abscissa=np.arange(5)))
        rec.log("fuzzy/rules", rr.Tensor(rules, dim_names=("e_trans set", "e_rot set")))


def _event(rec, t: _Tables, episode, step, log_time_ns, text, level) -> None:
    t.set_time(rec, int(episode), int(step), int(log_time_ns))
    rec.log("events", rr.TextLog(text, level=level))


def _events(rec: rr.RecordingStream, t: _Tables) -> None:
    for c in t.corrections.itertuples():
        level = rr.TextLogLevel.INFO if c.success else rr.TextLogLevel.WARN
        text = (
            f"episode {c.episode} step {c.step}: {c.expert or 'expert'} correction at "
            f"{c.bifurcation}: {c.outcome} after {c.iterations} iterations, final e_trans "
            f"{c.e_trans_final_mm:.2f} mm, e_rot {c.e_rot_final_deg:.1f} deg"
        )
        _event(rec, t, c.episode, c.step, c.log_time_ns, text, level)
    for x in _crossings(t).itertuples():
        level = rr.TextLogLevel.INFO if x.intended else rr.TextLogLevel.WARN
        text = (
            f"episode {x.episode} step {x.step}: crossed {x.bifurcation} into {x.entered} "
            f"(expert: {x.daughter}); deviation {abs(x.e_trans_px):.1f} px + "
            f"{abs(x.e_rot_px):.1f} px"
        )
        _event(rec, t, x.episode, x.step, x.log_time_ns, text, level)
    p = t.perception
    if not p.empty:
        for r in p[~p["ok"]].itertuples():
            text = f"episode {r.episode} step {r.step}: perception failed ({r.failure})"
            _event(rec, t, r.episode, r.step, r.log_time_ns, text, rr.TextLogLevel.WARN)
    for summary in t.summaries.itertuples():
        end = t.start_ns.get(summary.episode, 0) + round(summary.sim_time_s * 1e9)
        if summary.success:
            text = (
                f"episode {summary.episode}: reached the target in {summary.length} steps, "
                f"{summary.sim_time_s:.1f} s, return {summary.episode_return:.1f}"
            )
            level = rr.TextLogLevel.INFO
        else:
            text = (
                f"episode {summary.episode}: failed ({summary.failure or 'no success'}) after "
                f"{summary.length} steps, return {summary.episode_return:.1f}"
            )
            level = rr.TextLogLevel.ERROR
        _event(rec, t, summary.episode, summary.length, end, text, level)
    levels = {
        "debug": "DEBUG",
        "info": "INFO",
        "warning": "WARN",
        "error": "ERROR",
        "fatal": "CRITICAL",
    }
    bounds = [
        (e, t.start_ns[e], t.start_ns[e] + round(d * 1e9))
        for e, d in zip(t.summaries["episode"], t.summaries["sim_time_s"], strict=True)
        if e in t.start_ns
    ]
    for log in t.logs.itertuples():
        for episode, lo, hi in bounds:
            if lo <= log.log_time_ns <= hi:
                step = _step_at(t, episode, log.log_time_ns)
                level = getattr(rr.TextLogLevel, levels.get(log.level, "INFO"))
                _event(rec, t, episode, step, log.log_time_ns, f"{log.name}: {log.message}", level)


def _step_at(t: _Tables, episode: int, log_time_ns: int) -> int:
    mine = t.steps[(t.steps["episode"] == episode) & (t.steps["log_time_ns"] <= log_time_ns)]
    return (
        int(mine["step"].max())
        + (1 if len(mine) and log_time_ns > mine["log_time_ns"].max() else 0)
        if len(mine)
        else 0
    )


def _overlays(rec: rr.RecordingStream, t: _Tables) -> None:
    """Centerline and tips per perceived state; the expert's target tip during a correction."""
    for r in t.perception.to_dict("records"):
        t.set_time(rec, r["episode"], r["step"], r["log_time_ns"])
        line = np.asarray(r["centerline_px"], float).reshape(-1, 2)
        if len(line) >= 2:
            rec.log(
                "camera/image/centerline",
                rr.LineStrips2D([line], colors=[(255, 150, 0)], radii=1.5),
            )
        else:
            rec.log("camera/image/centerline", rr.Clear(recursive=False))
        for name, color in (("perceived", (80, 140, 230)), ("truth", (40, 200, 90))):
            tip = (r[f"{name}.tip_x_px"], r[f"{name}.tip_y_px"])
            heading = math.radians(r[f"{name}.heading_deg"])
            vec = (HEADING_PX * math.cos(heading), -HEADING_PX * math.sin(heading))  # y down
            rec.log(
                f"camera/image/tip_{name}",
                rr.Points2D([tip], radii=5.0, colors=[color]),
                rr.Arrows2D(origins=[tip], vectors=[vec], colors=[color], radii=1.2),
            )
    target_until: dict[tuple[int, int], bool] = {}
    for c in t.corrections.to_dict("records"):
        t.set_time(rec, c["episode"], c["step"], c["log_time_ns"])
        tip = (c["target.tip_x_px"], c["target.tip_y_px"])
        rec.log(
            "camera/image/expert_target",
            rr.Points2D(
                [tip], radii=7.0, colors=[(220, 40, 40)], labels=[f"expert pose {c['bifurcation']}"]
            ),
        )
        target_until[(c["episode"], c["step"] + 1)] = True
    for episode, step in target_until:  # the target is shown during its step only
        rows = t.steps[(t.steps["episode"] == episode) & (t.steps["step"] == step - 1)]
        if len(rows):
            log_ns = int(rows["log_time_ns"].iloc[0]) + 1
            t.set_time(rec, episode, step, log_ns)
            rec.log("camera/image/expert_target", rr.Clear(recursive=False))


def _jpeg(image: np.ndarray, quality: int) -> rr.EncodedImage | rr.Image:
    if quality <= 0:
        return rr.Image(image)
    import cv2

    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        return rr.Image(image)
    return rr.EncodedImage(contents=data.tobytes(), media_type="image/jpeg")


def export_episodes(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    episodes: Iterable[int] | None = None,
    jpeg_quality: int = 90,
) -> dict[str, Any]:
    """Write ``out`` (.rrd) from the recording ``path`` (a file or a split run's folder);
    ``episodes`` None: all. Returns counts (episodes, steps, frames) for the caller."""
    files = reader.recording_files(path)
    wanted = None if episodes is None else list(episodes)
    tables = _Tables(files, wanted)
    info = reader.read_info(files[0])
    digest = hashlib.sha256(
        json.dumps([str(f.name) for f in files] + sorted(tables.offset)).encode()
    ).hexdigest()[:16]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = _stream(f"cathlog-view-{digest}", out, episode_blueprint())
    try:
        _static(rec, info)
        _series(rec, tables)
        _fuzzy(rec, tables)
        _events(rec, tables)
        _overlays(rec, tables)
        frames = 0
        keep = set(tables.offset)
        for f in files:
            held = set(tables.summaries.loc[tables.summaries["file"] == f.name, "episode"])
            wanted = held & keep
            # one episode: read just its time range; more: one pass over the file
            only = next(iter(wanted)) if len(wanted) == 1 else None
            for frame in reader.iter_frames(f, episode=only) if wanted else ():
                if frame.step < 0 or frame.episode not in wanted:
                    continue
                tables.set_time(rec, frame.episode, frame.step, frame.log_time_ns)
                rec.log("camera/image", _jpeg(frame.image, jpeg_quality))
                frames += 1
        rec.flush()
    finally:
        rec.disconnect()
    return {
        "episodes": len(keep),
        "steps": len(tables.steps),
        "frames": frames,
        "path": str(out),
    }


# --- the study export ------------------------------------------------------------------------
# per block (entity root: the block's slug, e.g. train-renal):
#   success/ALGO/SEED, success/ALGO/mean   the success rate over the last `window` episodes
#   return/ALGO/SEED                       the episode return, rolling mean (training only)
#   error/ALGO/SEED                        the error at bifurcations per counted episode (px)
#   histogram/ALGO                         the error distribution (bar chart, shared bins)
#   tests                                  Table I and the tests (markdown)
TEST_COLUMNS = ("Metric", "Comparison", "p", "p (Holm)", "Sig.", "P(improvement)", "Cliff's δ")
TABLE_COLUMNS = ("Algorithm", "Runs", "Flanked success", "Plain success", "Avg. Error (px)")
NO_LEGEND = rrb.PlotLegend(visible=False)  # the colours are the algorithms' (titled below)


def _histogram_grid(block, counted: dict[str, int]) -> rrb.Grid:
    views = [
        rrb.BarChartView(
            origin=f"{block.slug}/histogram/{a}",
            name=f"{a}, n={counted.get(a, 0)}",
            plot_legend=NO_LEGEND,
        )
        for a in block.algorithms
    ]
    return rrb.Grid(*views, grid_columns=max(1, math.ceil(math.sqrt(len(views)))))


def _block_tab(block, window: int, counted: dict[str, int]) -> rrb.Container:
    slug = block.slug
    runs = "evaluation run" if block.section == "eval" else "training run"
    curves = [
        rrb.TimeSeriesView(
            origin=f"{slug}/success",
            name=f"success rate over the last {window} episodes, per {runs}",
            plot_legend=NO_LEGEND,
        )
    ]
    if block.section != "eval":
        curves.append(
            rrb.TimeSeriesView(
                origin=f"{slug}/return",
                name="episode return (rolling mean), per run",
                plot_legend=NO_LEGEND,
            )
        )
    curves.append(
        rrb.TimeSeriesView(
            origin=f"{slug}/error",
            name="error at bifurcations (px) per counted episode; below, per algorithm",
            plot_legend=NO_LEGEND,
        )
    )
    return rrb.Vertical(
        rrb.Horizontal(*curves),
        rrb.Horizontal(
            _histogram_grid(block, counted),
            rrb.TextDocumentView(origin=f"{slug}/tests", name="Table I and the tests"),
        ),
        row_shares=[2, 3],
        name=block.title,
    )


def _pooled_errors(study) -> dict[str, dict[str, np.ndarray]]:
    """slug -> algorithm -> the errors of every counted episode of its runs (px)."""
    # matplotlib (through cathlog.analysis) loads only for a study's view (start-up cost)
    from cathlog.analysis.metrics import counted_errors

    return {
        block.slug: {
            a: np.concatenate(
                [
                    counted_errors(r, study.config.metrics).to_numpy(float)
                    for r in study.runs_of(block, a)
                ]
                or [np.zeros(0)]
            )
            for a in block.algorithms
        }
        for block in study.blocks
    }


def study_blueprint(study, active_tab: int = 0) -> rrb.Blueprint:
    """One tab per block (training first), each with its curves, one error histogram per
    algorithm (titled with the number of episodes it counts) and Table I with the tests."""
    counted = {s: {a: len(v) for a, v in e.items()} for s, e in _pooled_errors(study).items()}
    window = study.config.metrics.window
    tabs = [_block_tab(b, window, counted.get(b.slug, {})) for b in study.blocks]
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=active_tab) if tabs else rrb.TextDocumentView(origin="about"),
        rrb.TimePanel(timeline="episode", state="collapsed"),
        collapse_panels=True,
    )


def _tests_markdown(study, block) -> str:
    """Table I (the columns that fit a panel) and every test of ``block``, as markdown."""
    # matplotlib (through cathlog.analysis) loads only for a study's view (start-up cost)
    from cathlog.analysis import tables as tb

    def pick(header, rows, columns):
        keep = [header.index(c) for c in columns]
        return [[row[i] for i in keep] for row in rows]

    tests = pick(tb.TEST_HEADER, tb.test_rows(study, block), TEST_COLUMNS)
    for row in tests:  # "sac-eil-gail vs sac" -> "vs sac": the proposed is named above
        row[1] = row[1].replace(f"{block.proposed} vs ", "vs ")
    columns = [c for c in TABLE_COLUMNS if block.section != "eval" or c != "Flanked success"]
    table = pick(tb.TABLE_I_HEADER, tb.table_i(study, block), columns)
    return "\n".join(
        [
            f"## {block.title}",
            tb.markdown(columns, table),
            f"### Tests: {block.proposed} against each other algorithm",
            "Seeds are the unit. p (Holm): adjusted over the comparisons of one metric. "
            "Stars: * p<0.05, ** p<0.01, *** p<0.001, ns not significant, n/a not computable "
            "(pvalues.csv of the report says why). P(improvement): the chance a run of "
            f"{block.proposed} beats one of the other; Cliff's δ: the same as -1..1.",
            "",
            tb.markdown(TEST_COLUMNS, tests),
        ]
    )


def _study_series(
    rec, entity: str, color, label: str, episodes, values, points: bool = False
) -> None:
    style = (
        rr.SeriesPoints(colors=[color], marker_sizes=2.0, names=label)
        if points
        else rr.SeriesLines(colors=[color], names=label, widths=3.0 if "mean" in label else 0.7)
    )
    rec.log(entity, style, static=True)
    rec.send_columns(
        entity,
        [rr.TimeColumn("episode", sequence=np.asarray(episodes, np.int64))],
        rr.Scalars.columns(scalars=np.asarray(values, float)),
    )


def export_study(study, out: str | os.PathLike[str]) -> Path:
    """The study's learning curves, error distributions and tests, one tab per block (a Study
    from :func:`cathlog.analysis.study.analyse`)."""
    # matplotlib (through cathlog.analysis) loads only for a study's view (start-up cost)
    from cathlog.analysis import plots
    from cathlog.analysis.metrics import counted_errors, trailing_success

    out = Path(out)
    window = study.config.metrics.window
    pooled = _pooled_errors(study)
    digest = hashlib.sha256("".join(f.sha256 for r in study.runs for f in r.files).encode())
    rec = _stream(f"cathlog-study-{digest.hexdigest()[:16]}", out, study_blueprint(study))
    try:
        rec.log(
            "about",
            rr.TextDocument(f"cathlog study: {len(study.runs)} runs", media_type="text/markdown"),
            static=True,
        )
        for block in study.blocks:
            slug = block.slug
            palette = plots.colors(block.algorithms)
            for algorithm in block.algorithms:
                color = tuple(int(255 * c) for c in palette[algorithm][:3])
                rates = []
                for run in study.runs_of(block, algorithm):
                    ep = run.episodes.sort_values("episode")
                    seed = run.seed if run.seed not in (None, "") else run.label
                    label = f"{algorithm} seed {seed}"
                    rate = trailing_success(ep["success"], window)
                    rates.append(rate)
                    _study_series(
                        rec, f"{slug}/success/{algorithm}/{seed}", color, label, ep["episode"], rate
                    )
                    if block.section != "eval":
                        smooth = ep["episode_return"].rolling(plots.RETURN_SMOOTHING, min_periods=1)
                        _study_series(
                            rec,
                            f"{slug}/return/{algorithm}/{seed}",
                            color,
                            label,
                            ep["episode"],
                            smooth.mean(),
                        )
                    errors = counted_errors(run, study.config.metrics)
                    if len(errors):
                        _study_series(
                            rec,
                            f"{slug}/error/{algorithm}/{seed}",
                            color,
                            label,
                            errors.index,
                            errors,
                            points=True,
                        )
                if rates:  # the mean across seeds, drawn over the runs
                    n = min(len(r) for r in rates)
                    mean = np.mean([r[:n] for r in rates], axis=0)
                    _study_series(
                        rec,
                        f"{slug}/success/{algorithm}/mean",
                        color,
                        f"{algorithm} mean",
                        np.arange(n),
                        mean,
                    )
            every = np.concatenate(list(pooled[slug].values()) or [np.zeros(0)])
            edges = np.histogram_bin_edges(every, bins=30) if len(every) else np.linspace(0, 1, 31)
            for algorithm, errors in pooled[slug].items():
                counts, _ = np.histogram(errors, bins=edges)
                color = tuple(int(255 * c) for c in palette[algorithm][:3])
                rec.log(
                    f"{slug}/histogram/{algorithm}",
                    rr.BarChart(counts, abscissa=edges[:-1], widths=np.diff(edges), color=color),
                    static=True,
                )
            rec.log(
                f"{slug}/tests",
                rr.TextDocument(_tests_markdown(study, block), media_type="text/markdown"),
                static=True,
            )
        rec.flush()
    finally:
        rec.disconnect()
    return out
