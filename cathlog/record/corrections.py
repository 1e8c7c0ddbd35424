"""An expert correction as recorded: ``info["correction"]`` -> ExpertCorrection + FuzzySteps.

The expert-in-the-loop wrapper (:mod:`cathlog.control.eil`) puts one plain dict per correction
in ``info["correction"]`` (the junction, the expert's target, the loop's summary and one entry
per fuzzy iteration). This module is the one place that knows that layout and turns it into
the schema's records, so the recorder wrapper stays a loop over topics.
"""

from __future__ import annotations

import math
from typing import Any

from cathlog import constants as K
from cathlog.record import schema as s

INFO_CORRECTION = K.INFO_CORRECTION
INFO_EXPERT_IMAGE = K.INFO_EXPERT_IMAGE


def _heading_deg(heading: Any) -> float:
    try:
        hx, hy = float(heading[0]), float(heading[1])
    except (TypeError, IndexError, ValueError):
        return 0.0
    return math.degrees(math.atan2(hy, hx)) if math.isfinite(hx + hy) else 0.0


def _finite(value: Any) -> float:
    """A recorded float: 0.0 for a missing or non-finite value."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) else 0.0


def _pose(tip: Any, d_px: Any, heading: Any = None) -> s.Pose2:
    tip = tip if tip is not None and len(tip) == 2 else (math.nan, math.nan)
    return s.Pose2((float(tip[0]), float(tip[1])), _heading_deg(heading), float(d_px))


def correction_records(
    record: dict[str, Any], *, episode: int, step: int, sim_time_s: float, policy_action
) -> tuple[s.ExpertCorrection, list[s.FuzzyStep]]:
    """The records of one correction that started at ``sim_time_s`` (s) in ``step``."""
    summary = record["summary"]
    iterations = record.get("steps", [])
    first = iterations[0] if iterations else None
    final = summary.get("final_pose", {}) or {}
    junction = record.get("junction", {})
    name = str(junction.get("key") or junction.get("vessel", ""))
    correction = s.ExpertCorrection(
        episode=episode,
        step=step,
        sim_time_s=sim_time_s,
        bifurcation=name,
        target=_pose(summary["p_target_px"], summary["d_target_px"]),
        start=_pose(first["tip_px"], first["d_current_px"]) if first else s.Pose2(),
        final=_pose(final.get("tip_px"), final.get("bend_offset_px", 0.0), final.get("heading")),
        e_trans_start_mm=10.0 * float(first["e_trans_cm"]) if first else math.nan,
        e_rot_start_deg=float(first["e_rot_deg"]) if first else math.nan,
        e_trans_final_mm=10.0 * float(summary["e_trans_cm"]),
        e_rot_final_deg=float(summary["e_rot_deg"]),
        iterations=int(summary["iterations"]),
        success=bool(summary["success"]),
        outcome=str(summary["reason"]),
        policy_action=tuple(float(v) for v in policy_action),
        daughter=str(record.get("target", {}).get("daughter", "")),
        push_mm=float(record.get("target", {}).get("push_mm", 0.0)),
        expert=str(record.get("target", {}).get("source", "")),
        side=int(summary.get("side", 0)),
        side_final=int(summary.get("side_final", 0)),
        encoder_start_deg=_finite(summary.get("encoder_start_deg")),
        encoder_final_deg=_finite(summary.get("encoder_final_deg")),
    )
    fuzzy_steps = []
    for it in iterations:
        fz = it["fuzzy"]
        after = it.get("pose_after", {}) or {}
        fuzzy_steps.append(
            s.FuzzyStep(
                episode=episode,
                step=step,
                iteration=int(it["iteration"]),
                sim_time_s=float(it["sim_time_s"]),
                e_trans_mm=10.0 * float(it["e_trans_cm"]),
                e_rot_deg=float(it["e_rot_deg"]),
                membership_trans=tuple(float(v) for v in fz["mu_trans"]),
                membership_rot=tuple(float(v) for v in fz["mu_rot"]),
                rule_activation=tuple(float(v) for v in fz["rule_activation"]),
                translation=float(it["translation_mm"]),
                rotation=float(it["rotation_deg"]),
                pose=_pose(
                    after.get("tip_px"), after.get("bend_offset_px", 0.0), after.get("heading")
                ),
                encoder_deg=_finite(it.get("encoder_deg")),
                side_estimate=int(it.get("side_estimate", 0)),
            )
        )
    return correction, fuzzy_steps


def bifurcation_error(record: dict[str, Any]) -> s.BifurcationError:
    """The deviation from the expert pose left at a junction (the paper's "Avg. Error")."""
    summary = record["summary"]
    junction = record.get("junction", {})
    return s.BifurcationError(
        bifurcation=str(junction.get("key") or junction.get("vessel", "")),
        e_trans_mm=10.0 * abs(float(summary["e_trans_cm"])),
        e_rot_deg=abs(float(summary["e_rot_deg"])),
    )
