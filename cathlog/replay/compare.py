"""Field-by-field comparison of a recorded record with its replayed twin.

:func:`differences` walks two schema records (``Step``, ``Perception``, ``EpisodeSummary``, a
tip pose) and lists every value that differs, named as the reader's columns are
(``observation.tip_x``, ``reward_terms.progress``, ``truth.tip_px.x``). Numbers differ by
their absolute difference; flags and names differ or not. :class:`Tally` keeps an episode's
count, its largest difference per field and the first difference in step order, and turns
them into a verdict: identical, within the tolerance, or differs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cathlog import constants as K
from cathlog.record import schema as s

VERDICT_IDENTICAL, VERDICT_TOLERANCE, VERDICT_DIFFERS = s.REPLAY_VERDICTS

_ELEMENT_NAMES: dict[str, tuple[str, ...]] = {
    "observation": K.OBS_NAMES,
    "final_observation": K.OBS_NAMES,
    "action": K.ACTION_NAMES,
    "policy_action": K.ACTION_NAMES,
}


@dataclass(frozen=True)
class Difference:
    """One value that differs: where, both values, and by how much (NaN: not a number)."""

    step: int
    field: str
    recorded: Any
    replayed: Any
    size: float

    def __str__(self) -> str:
        size = "" if math.isnan(self.size) else f" (|diff| {self.size:.3g})"
        return (
            f"step {self.step}, {self.field}: recorded {_text(self.recorded)}, "
            f"replayed {_text(self.replayed)}{size}"
        )


def _text(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if abs(value) < 1e6 else f"{value:.6g}"
    return repr(value)


def _numeric(a: Any) -> bool:
    return isinstance(a, int | float | np.integer | np.floating) and not isinstance(a, bool)


def _both_nan(a: float, b: float) -> bool:
    return math.isnan(a) and math.isnan(b)


def compare_values(name: str, a: Any, b: Any, step: int, out: list[Difference]) -> int:
    """Append the differences of ``a`` (recorded) and ``b`` (replayed) under ``name`` to
    ``out``; returns the number of values compared."""
    if isinstance(a, s.Pose2) and isinstance(b, s.Pose2):
        n = compare_values(f"{name}.tip_px.x", a.tip_px[0], b.tip_px[0], step, out)
        n += compare_values(f"{name}.tip_px.y", a.tip_px[1], b.tip_px[1], step, out)
        n += compare_values(f"{name}.heading_deg", a.heading_deg, b.heading_deg, step, out)
        return n + compare_values(
            f"{name}.bend_offset_px", a.bend_offset_px, b.bend_offset_px, step, out
        )
    if dataclasses.is_dataclass(a) and type(a) is type(b):  # e.g. a BifurcationError
        return sum(
            compare_values(f"{name}.{f.name}", getattr(a, f.name), getattr(b, f.name), step, out)
            for f in dataclasses.fields(a)
        )
    if isinstance(a, dict) and isinstance(b, dict):
        n = 0
        for key in sorted(set(a) | set(b)):
            n += compare_values(f"{name}.{key}", a.get(key), b.get(key), step, out)
        return n
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a, float), np.asarray(b, float)
        if a.shape != b.shape:
            out.append(Difference(step, f"{name}.shape", a.shape, b.shape, math.nan))
            return 1
        gap = np.abs(a - b)
        gap[np.isnan(a) & np.isnan(b)] = 0.0
        if gap.size and not np.all(gap == 0):
            worst = int(np.nanargmax(np.where(np.isnan(gap), np.inf, gap)))
            out.append(Difference(step, name, a.flat[worst], b.flat[worst], float(gap.flat[worst])))
        return 1
    if isinstance(a, tuple) and isinstance(b, tuple):
        if len(a) != len(b):
            out.append(Difference(step, f"{name}.length", len(a), len(b), math.nan))
            return 1
        labels = _ELEMENT_NAMES.get(name.rsplit(".", 1)[-1], ())
        if len(labels) != len(a):
            labels = tuple(str(i) for i in range(len(a)))
        return sum(
            compare_values(f"{name}.{label}", x, y, step, out)
            for label, x, y in zip(labels, a, b, strict=True)
        )
    if _numeric(a) and _numeric(b):
        x, y = float(a), float(b)
        if x != y and not _both_nan(x, y):
            out.append(Difference(step, name, x, y, abs(x - y)))
        return 1
    if a != b:
        out.append(Difference(step, name, a, b, math.nan))
    return 1


def differences(
    recorded: Any, replayed: Any, step: int, prefix: str = "", skip: tuple[str, ...] = ()
) -> tuple[int, list[Difference]]:
    """(values compared, differences) of two records of one schema dataclass."""
    out: list[Difference] = []
    n = 0
    for f in dataclasses.fields(recorded):
        if f.name in skip:
            continue
        a, b = getattr(recorded, f.name), getattr(replayed, f.name)
        n += compare_values(f"{prefix}{f.name}", a, b, step, out)
    return n, out


def tip_values(msg: Any) -> tuple[float, float, float]:
    """(x px, y px, heading deg with y up) of a foxglove.PoseInFrame written by the recorder."""
    q = msg.pose.orientation
    return msg.pose.position.x, msg.pose.position.y, -math.degrees(2.0 * math.atan2(q.z, q.w))


@dataclass
class Tally:
    """An episode's comparison so far: counts, the first difference, the largest per field."""

    tolerance: float = 0.0
    compared: int = 0
    differing: int = 0
    first: Difference | None = None
    first_beyond: Difference | None = None  # the first beyond the tolerance (or discrete)
    largest: dict[str, float] = field(default_factory=dict)  # field group -> max |diff|
    discrete: list[Difference] = field(default_factory=list)  # flags and names that differ

    def add(self, compared: int, found: list[Difference]) -> None:
        self.compared += compared
        self.differing += len(found)
        for d in found:
            if self.first is None:
                self.first = d
            beyond = math.isnan(d.size) or d.size > self.tolerance
            if beyond and self.first_beyond is None:
                self.first_beyond = d
            group = d.field.split(".", 1)[0]
            if math.isnan(d.size):
                self.discrete.append(d)
            size = math.inf if math.isnan(d.size) else d.size
            self.largest[group] = max(self.largest.get(group, 0.0), size)

    @property
    def verdict(self) -> str:
        if self.first is None:
            return VERDICT_IDENTICAL
        return VERDICT_DIFFERS if self.first_beyond is not None else VERDICT_TOLERANCE

    @property
    def reported(self) -> Difference | None:
        """The difference to name: the first beyond the tolerance, else the first."""
        return self.first_beyond or self.first

    def result(
        self, episode: int, mode: str, verdict: str, stats: dict[str, float], sim_time_s: float
    ) -> s.ReplayResult:
        """The episode's ``/replay/result`` record: the verdict, the difference to name (the
        first beyond the tolerance, else the first) and the counts, with the mode's stats."""
        d = self.reported
        return s.ReplayResult(
            episode=episode,
            mode=mode,
            verdict=verdict,
            first_step=d.step if d else -1,
            first_field=d.field if d else "",
            recorded=repr(d.recorded) if d else "",
            replayed=repr(d.replayed) if d else "",
            difference=d.size if d else math.nan,
            compared=self.compared,
            differing=self.differing,
            stats=stats,
            sim_time_s=sim_time_s,
        )
