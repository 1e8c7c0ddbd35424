"""``--mode perception``: the perception pipeline again, offline, on a recording's frames.

No simulator runs. The recorded frames come from a :class:`~cathlog.replay.recorded_frames.
RecordedFrames` source into the same :class:`~cathlog.vision.perception.Perceiver` the env
uses (segmenter, skeleton, tip, D, the tracker's ROI and reuse of the last valid pose, the
roadmap's bifurcations), set up as the recording's env was (``config["env"]``: the camera's
size and scale, the catheter's bend length, the phantom's entry point and lumens) unless a
``PerceptionConfig`` (``--segmenter``, ``--perception-config``) says otherwise.

Each frame is compared with what the recording holds for that state (``/perception``): with
the recorded estimate always, and with the ground truth where the recording has it
(``Perception.has_truth``: simulator frames; a real camera's have none). Definitions:

* a *failure*: the frame gave no fresh pose (the estimate failed and a previous pose was
  reused, or none was held yet); the recording's are its states with
  ``consecutive_failures > 0`` or ``ok`` False;
* *tip error*: the distance (px) between two tips; *D error*: |difference| of the signed bend
  offsets (px). Against the recorded estimate both frames need a fresh pose; against the
  truth the side measured does.

A recording holds one frame per state: the last the live run took. After a failure the live
perception re-acquired (fresh renders); the recorded frame is the last of them, so replaying
the same pipeline on raw frames gives the recorded poses again, exactly. Frames recorded
every N states only (``--frame-every N``) give the tracker another history (its ROI follows
the last tip), and lossy frame encodings give other pixels: the replay then differs from the
live run, and says by how much.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cathlog.errors import ConfigError, ReplayError
from cathlog.record import schema as s
from cathlog.record.wrapper import decimate
from cathlog.replay import load
from cathlog.replay.compare import Tally, differences
from cathlog.replay.output import ReplayWriter
from cathlog.replay.recorded_frames import RecordedFrames
from cathlog.sim.camera import Camera
from cathlog.sim.env import EnvConfig
from cathlog.vision.perception import Perceiver, PerceptionConfig
from cathlog.vision.tracker import SOURCE_FRESH, SOURCE_REACQUIRED

MODE = "perception"
INPUT_TOPICS = (
    s.TOPIC_IMAGE,
    s.TOPIC_PERCEPTION,
    s.TOPIC_SKELETON,
    s.TOPIC_TIP,
    s.TOPIC_STEP,
    s.TOPIC_SUMMARY,
)
# Perception fields compared for "identical": the pose and the outcome. The counters count
# the live run's re-acquisitions, which a recording cannot replay; the truth is copied.
_COMPARED_SKIP = (
    "episode",
    "step",
    "sim_time_s",
    "centerline_px",
    "skeleton_px",
    "consecutive_failures",
    "total_failures",
    "truth",
    "has_truth",
)


@dataclass
class PerceptionEpisode:
    """One episode's frames perceived again."""

    episode: int
    diffs: list[s.PerceptionDiff]
    tally: Tally
    steps: int  # the recorded episode's steps (for speed figures)
    wall_s: float  # never written; speed figures only
    sim_time_s: float = 0.0

    @property
    def verdict(self) -> str:
        return self.tally.verdict

    def stats(self) -> dict[str, float]:
        return perception_stats(self.diffs)

    def line(self) -> str:
        st = self.stats()
        head = f"episode {self.episode}: {int(st['frames'])} frames, {self.verdict}"
        parts = [
            f"failures {int(st['failures'])} (recorded {int(st['recorded_failures'])})",
            f"identical {int(st['identical'])}",
            f"tip vs recorded median {st['tip_error_px.median']:.2f} px",
        ]
        if st["truth_frames"]:
            parts.append(
                f"tip vs truth median {st['tip_error_truth_px.median']:.2f} px "
                f"(recorded {st['recorded_tip_error_truth_px.median']:.2f})"
            )
            parts.append(
                f"D vs truth median {st['bend_offset_error_truth_px.median']:.2f} px "
                f"(recorded {st['recorded_bend_offset_error_truth_px.median']:.2f})"
            )
        return f"{head}: " + ", ".join(parts)

    def result(self) -> s.ReplayResult:
        return self.tally.result(self.episode, MODE, self.verdict, self.stats(), self.sim_time_s)


ERROR_FIELDS = (
    "tip_error_px",
    "bend_offset_error_px",
    "tip_error_truth_px",
    "bend_offset_error_truth_px",
    "recorded_tip_error_truth_px",
    "recorded_bend_offset_error_truth_px",
)


def perception_stats(diffs: list[s.PerceptionDiff]) -> dict[str, float]:
    """Counts and error quantiles (median, p95, max; px) of some frames' diffs."""
    out: dict[str, float] = {
        "frames": float(len(diffs)),
        "failures": float(sum(not d.ok for d in diffs)),
        "recorded_failures": float(sum(d.has_recorded and not d.recorded_ok for d in diffs)),
        "identical": float(sum(d.identical for d in diffs)),
        "truth_frames": float(sum(d.has_truth for d in diffs)),
    }
    for name in ERROR_FIELDS:
        values = np.array([getattr(d, name) for d in diffs], float)
        values = values[np.isfinite(values)]
        for q, label in ((50, "median"), (95, "p95"), (100, "max")):
            out[f"{name}.{label}"] = float(np.percentile(values, q)) if values.size else math.nan
    return out


def resolve_config(source: load.Source, segmenter: str | None, overrides: dict | None):
    """The PerceptionConfig to replay with: the recording's, then ``overrides`` (fields of
    PerceptionConfig, e.g. from ``--perception-config``), then ``segmenter``."""
    recorded = source.config.get("env", {}).get("perception", {})
    config = load.from_dict(PerceptionConfig, recorded, "env.perception")
    changes = {k: load.tuples(v) for k, v in (overrides or {}).items()}
    if segmenter:
        changes["segmenter"] = segmenter
    known = [f.name for f in dataclasses.fields(PerceptionConfig)]
    unknown = sorted(set(changes) - set(known))
    if unknown:
        raise ConfigError(
            f"--perception-config: unknown fields {unknown}; PerceptionConfig has "
            f"{', '.join(known)}"
        )
    try:
        return dataclasses.replace(config, **changes)
    except (ConfigError, TypeError, ValueError) as err:
        raise ConfigError(f"--perception-config / --segmenter: {err}") from None


def _pose(tip, heading, d_px) -> s.Pose2:
    """As the recorder turns the env's pose dict into a Pose2 (same floats, same atan2)."""
    hx, hy = float(heading[0]), float(heading[1])
    return s.Pose2(
        tip_px=(float(tip[0]), float(tip[1])),
        heading_deg=math.degrees(math.atan2(hy, hx)),
        bend_offset_px=float(d_px),
    )


def _gap(a: s.Pose2, b: s.Pose2) -> tuple[float, float]:
    """(tip distance, |D difference|), px."""
    dx, dy = a.tip_px[0] - b.tip_px[0], a.tip_px[1] - b.tip_px[1]
    return math.hypot(dx, dy), abs(a.bend_offset_px - b.bend_offset_px)


def _gray(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:  # an rgb8 camera: perception works on gray levels
        import cv2

        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image


def replay_perception(
    source: load.Source,
    episodes: list[int],
    *,
    config=None,
    tolerance: float = 0.0,
    writer: ReplayWriter | None = None,
    phantom: str | None = None,
    on_episode: Callable[[PerceptionEpisode], None] | None = None,
) -> list[PerceptionEpisode]:
    """Perceive the recorded frames of ``episodes`` again with ``config`` (a
    PerceptionConfig; default the recording's) and compare (see the module docstring)."""
    if not source.info.message_counts.get(s.TOPIC_IMAGE, 0):
        raise ReplayError(
            f"recording {source.path} holds no camera frames ({s.TOPIC_IMAGE} is empty: it "
            "was recorded with --frame-every 0); --mode perception needs them: record again "
            "with --frame-every 1 (or N), or replay --mode actions to re-render them"
        )
    config = config or resolve_config(source, None, None)
    phantom_obj, env_cfg = _phantom_and_camera(source, phantom)
    env_cfg = env_cfg if env_cfg is not None else EnvConfig(phantom=phantom_obj.path)
    camera = Camera(phantom_obj, env_cfg.camera)  # the static scene only: lumens, entry, scale
    spec = camera.spec
    entry_px = camera.to_px(phantom_obj.entry_point)
    frames = RecordedFrames(source.path)
    perceiver = Perceiver(
        config,
        entry_px=entry_px,
        bend_px=env_cfg.catheter.bend_length_mm / spec.mm_per_px,
        vessel_mask=camera.vessel_mask,
        source=frames,
    )
    recorded = load.read_episodes(source, episodes)
    entry_pose = _pose(entry_px, (1.0, 0.0), 0.0)  # the env's pose before anything was seen
    results = []
    for episode in episodes:
        start = time.perf_counter()
        by_step = {p.step: p for p in recorded.get(episode, load.EpisodeRecords()).perception}
        perceiver.reset()
        held: s.Pose2 | None = None
        tally = Tally(tolerance)
        diffs: list[s.PerceptionDiff] = []
        out: list[tuple[int, s.Perception]] = []
        for frame in frames.play(episode):
            if frame.image.shape[:2] != (spec.height_px, spec.width_px):
                raise ReplayError(
                    f"recording {source.path}: episode {episode}'s frames are "
                    f"{frame.image.shape[1]}x{frame.image.shape[0]} px, its camera config "
                    f"{spec.width_px}x{spec.height_px}; perception needs the camera's scale: "
                    "check the recording's env.camera config"
                )
            perceived = perceiver.perceive(_gray(frame.image))
            est = perceived.estimate
            fresh = perceived.track.source in (SOURCE_FRESH, SOURCE_REACQUIRED)
            if est.ok:
                held = _pose(est.tip_px, est.heading, est.bend_offset_px)
            pose = held or entry_pose
            mine = by_step.get(frame.step)
            counters = perceived.track.counters
            replayed = s.Perception(
                episode=episode,
                step=max(frame.step, 0),
                sim_time_s=frame.sim_time_s,
                ok=bool(est.ok),
                failure=est.failure,
                centerline_px=decimate(np.asarray(est.centerline_px, float)),
                perceived=pose,
                truth=mine.truth if mine is not None else s.Pose2(),
                skeleton_px=0,
                consecutive_failures=counters.consecutive_failures,
                total_failures=counters.failures,
                has_truth=bool(mine is not None and mine.truth_known),
            )
            replayed = dataclasses.replace(replayed, skeleton_px=len(replayed.centerline_px))
            diff = _diff(frame, episode, fresh, pose, mine)
            diffs.append(diff)
            if mine is not None:
                tally.add(*differences(mine, replayed, frame.step, "perception.", _COMPARED_SKIP))
            out.append((frame.log_time_ns, replayed))
        steps = len(recorded.get(episode, load.EpisodeRecords()).steps)
        result = PerceptionEpisode(
            episode=episode,
            diffs=diffs,
            tally=tally,
            steps=steps,
            wall_s=time.perf_counter() - start,
            sim_time_s=source.summaries[episode][1].sim_time_s,
        )
        results.append(result)
        if writer is not None:
            _write_episode(writer, source, episode, out, result)
        if on_episode is not None:
            on_episode(result)
    return results


def _phantom_and_camera(source: load.Source, phantom: str | None):
    """(phantom, the recording's EnvConfig or None when it stores none: a real camera's)."""
    phantom_obj = load.source_phantom(source, phantom)
    if "env" not in source.config:
        return phantom_obj, None
    return phantom_obj, load.env_config(source, phantom_obj)


def _diff(frame, episode: int, fresh: bool, pose: s.Pose2, mine: s.Perception | None):
    """The frame's PerceptionDiff (errors NaN where a side has no fresh pose)."""
    nan = math.nan
    recorded_fresh = bool(mine is not None and mine.ok and mine.consecutive_failures == 0)
    truth = mine is not None and mine.truth_known
    errs = dict.fromkeys(ERROR_FIELDS, nan)
    if fresh and recorded_fresh:
        errs["tip_error_px"], errs["bend_offset_error_px"] = _gap(pose, mine.perceived)
    if truth and fresh:
        errs["tip_error_truth_px"], errs["bend_offset_error_truth_px"] = _gap(pose, mine.truth)
    if truth and recorded_fresh:
        tip, d = _gap(mine.perceived, mine.truth)
        errs["recorded_tip_error_truth_px"], errs["recorded_bend_offset_error_truth_px"] = tip, d
    return s.PerceptionDiff(
        episode=episode,
        step=max(frame.step, 0),
        sim_time_s=frame.sim_time_s,
        ok=fresh,
        recorded_ok=recorded_fresh,
        has_recorded=mine is not None,
        has_truth=truth,
        identical=mine is not None and mine.perceived == pose and recorded_fresh == fresh,
        **errs,
    )


def _write_episode(writer, source, episode, out, result: PerceptionEpisode) -> None:
    start, end = source.episode_range(episode)
    writer.copy(INPUT_TOPICS, start, end)
    for (t, record), diff in zip(out, result.diffs, strict=True):
        writer.write_record(s.TOPIC_REPLAY_PERCEPTION, record, t)
        writer.write_record(s.TOPIC_REPLAY_PERCEPTION_DIFF, diff, t)
        if len(record.centerline_px):
            writer.write(s.TOPIC_REPLAY_SKELETON, s.skeleton_message(record.centerline_px, t), t)
        p = record.perceived
        writer.write(s.TOPIC_REPLAY_TIP, s.tip_message(p.tip_px, p.heading_deg, t), t)
    writer.write_record(s.TOPIC_REPLAY_RESULT, result.result(), end)
    writer.flush()


# --- the report ---------------------------------------------------------------------------------
def table(results: list[PerceptionEpisode]) -> list[dict[str, float]]:
    """One row per episode and one overall ("all"), as :func:`perception_stats` gives them."""
    rows = [{"episode": r.episode, **r.stats()} for r in results]
    everything = [d for r in results for d in r.diffs]
    rows.append({"episode": "all", **perception_stats(everything)})  # type: ignore[dict-item]
    return rows


def format_table(rows: list[dict]) -> str:
    """The table as fixed-width text (px; medians and p95)."""
    cols = [
        ("episode", "episode", "{}"),
        ("frames", "frames", "{:.0f}"),
        ("failures", "fail", "{:.0f}"),
        ("recorded_failures", "fail rec", "{:.0f}"),
        ("identical", "identical", "{:.0f}"),
        ("tip_error_px.median", "tip-rec med", "{:.2f}"),
        ("tip_error_px.p95", "p95", "{:.2f}"),
        ("bend_offset_error_px.median", "D-rec med", "{:.2f}"),
        ("tip_error_truth_px.median", "tip-truth med", "{:.2f}"),
        ("tip_error_truth_px.p95", "p95", "{:.2f}"),
        ("recorded_tip_error_truth_px.median", "rec tip-truth", "{:.2f}"),
        ("bend_offset_error_truth_px.median", "D-truth med", "{:.2f}"),
        ("bend_offset_error_truth_px.p95", "p95", "{:.2f}"),
        ("recorded_bend_offset_error_truth_px.median", "rec D-truth", "{:.2f}"),
    ]
    header = [c[1] for c in cols]
    body = [
        [("-" if _is_nan(row[key]) else fmt.format(row[key])) for key, _, fmt in cols]
        for row in rows
    ]
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)


def _is_nan(value) -> bool:
    return isinstance(value, float) and math.isnan(value)


def figure(results: list[PerceptionEpisode], path: Path, title: str) -> Path:
    """A small report figure: tip and D errors (px), recorded vs replay vs truth, as boxes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    diffs = [d for r in results for d in r.diffs]
    panels = (
        ("tip error (px)", "tip_error"),
        ("bend offset D error (px)", "bend_offset_error"),
    )
    series = (
        ("replay vs recorded", "{}_px"),
        ("recorded vs truth", "recorded_{}_truth_px"),
        ("replay vs truth", "{}_truth_px"),
    )
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), constrained_layout=True)
    for ax, (label, stem) in zip(axes, panels, strict=True):
        data, names = [], []
        for name, pattern in series:
            values = np.array([getattr(d, pattern.format(stem)) for d in diffs], float)
            values = values[np.isfinite(values)]
            if values.size:
                data.append(values)
                names.append(f"{name}\n(n={values.size})")
        if data:
            ax.boxplot(data, showfliers=True, whis=(5, 95))
            ax.set_xticks(range(1, len(names) + 1), names, fontsize=8)
        else:
            ax.text(0.5, 0.5, "no frame with a pose on both sides", ha="center", va="center")
        ax.set_ylabel(f"{label}; box: quartiles, whiskers: 5-95 %", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    st = perception_stats(diffs)
    fig.suptitle(
        f"{title}\n{int(st['frames'])} frames, failures: replay {int(st['failures'])}, recorded "
        f"{int(st['recorded_failures'])}; identical poses {int(st['identical'])}",
        fontsize=9,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
