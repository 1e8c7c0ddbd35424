"""Reusing a person's corrections: :class:`DesignationReplay` plays recorded human designations
back at the same junctions of new runs (other seeds, other algorithms).

**When a recorded designation matches.** At a junction of the new run, a recorded correction
is a candidate when

1. the anatomy is the same: the SHA-256 of the phantom file the episode ran in equals the one
   the recording's episode ran in (a built-in phantom, or the same generated anatomy);
2. the junction is the same: the same key ``vessel@arc`` (the branch point, to 0.1 mm);
3. the situation is the same: the tip now (perceived, px) lies within ``tip_tolerance_px``
   of the tip where the recorded correction started (its ``start`` pose).

The nearest such correction (by tip distance) gives the target pose, the daughter, the push
and the side; it is marked ``source="replay"`` and keeps who designated it first. **Where
none matches**, the fallback expert answers (the scripted oracle by default; None: the policy
acts). :attr:`DesignationReplay.counts` counts both, by reason.

Which recorded corrections are played: those designated by a person (``expert == "human"``
in the recording); a recording without any uses all its corrections (an oracle's or a
scripted expert's), so a pipeline can be tried without a person.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from cathlog.control.expert import Expert, ExpertTarget, Junction, OracleConfig
from cathlog.control.pose_source import PoseSource, make_pose_source
from cathlog.errors import ConfigError

MATCHED = "matched"
NO_ANATOMY = "other anatomy"
NO_JUNCTION = "junction never designated"
TIP_FAR = "tip farther than the tolerance"


@dataclass(frozen=True, eq=False)
class Designation:
    """One recorded designation and the situation it was made in."""

    phantom_sha256: str
    junction: str  # vessel@arc
    start_tip_px: np.ndarray  # (2,) where the correction started, px
    target: ExpertTarget


def phantom_digest(env) -> str:
    """The SHA-256 of the phantom file ``env`` runs in now (as ``info["phantom"]``)."""
    return hashlib.sha256(env.unwrapped.phantom.source.encode()).hexdigest()


class DesignationReplay(Expert):
    """A recorded person's designations where the situation matches (module docstring).

    Args:
        designations: what may be replayed.
        fallback: who answers elsewhere (None: the policy acts).
        tip_tolerance_px: how far the tip now may be from the recorded start, px.
        pose_source: perceives the tip now; default the env's vision pipeline.
        max_ahead_mm: decline while the branch point is farther ahead, mm (the oracle's rule).
    """

    name = "replay"

    def __init__(
        self,
        designations: list[Designation],
        *,
        fallback: Expert | None = None,
        tip_tolerance_px: float = 15.0,
        pose_source: PoseSource | None = None,
        max_ahead_mm: float = OracleConfig().max_ahead_mm,
    ):
        if not tip_tolerance_px >= 0:
            raise ConfigError(f"replay tip tolerance must be >= 0 px, got {tip_tolerance_px}")
        self.designations = designations
        self.fallback = fallback
        self.tip_tolerance_px = tip_tolerance_px
        self.pose_source = pose_source
        self.max_ahead_mm = max_ahead_mm
        self.counts: Counter[str] = Counter()
        self.episode = 0
        self._digest: str | None = None

    def reset(self, episode: int) -> None:
        self.episode = episode
        self._digest = None
        if self.fallback is not None:
            self.fallback.reset(episode)

    def match(self, env, junction: Junction) -> tuple[Designation | None, str]:
        """The recorded designation for this situation, or None and why not."""
        base = env.unwrapped
        if self._digest is None:
            self._digest = phantom_digest(base)
        same_anatomy = [d for d in self.designations if d.phantom_sha256 == self._digest]
        if not same_anatomy:
            return None, NO_ANATOMY
        here = [d for d in same_anatomy if d.junction == junction.key]
        if not here:
            return None, NO_JUNCTION
        if self.pose_source is None:
            self.pose_source = make_pose_source("vision", base, track=False)
        frame = base.frame()
        reading = self.pose_source(frame)
        tip = reading.tip_px if reading.ok else np.asarray(frame.tip_px, float)
        gaps = [float(np.linalg.norm(d.start_tip_px - tip)) for d in here]
        best = int(np.argmin(gaps))
        if not gaps[best] <= self.tip_tolerance_px or not math.isfinite(gaps[best]):
            return None, TIP_FAR
        return here[best], MATCHED

    def target(self, env, junction: Junction) -> ExpertTarget | None:
        base = env.unwrapped
        if (
            math.isfinite(junction.arc_mm)
            and junction.arc_mm - base.sim.tip_arc > self.max_ahead_mm
        ):
            return None  # not yet, as the oracle and the human expert: decided at the junction
        found, why = self.match(env, junction)
        if found is not None:
            self.counts[MATCHED] += 1
            meta = {**found.target.meta, "replay": MATCHED}
            return replace(found.target, meta=meta)
        answer = self.fallback.target(env, junction) if self.fallback is not None else None
        if answer is not None:  # a junction the fallback declines is not counted as one
            self.counts[why] += 1
            answer.meta.update(replay=f"fallback: {why}")
        return answer
