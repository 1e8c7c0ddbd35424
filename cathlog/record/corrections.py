"""Expert poses as recorded: ``info["correction"]`` -> ExpertCorrection + FuzzySteps, and the
deviations from the expert pose (``info["correction"]``, ``info["bifurcation_crossings"]``) ->
the episode summary's BifurcationErrors.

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


def _designation(target: dict[str, Any]) -> dict[str, Any]:
    """The ExpertCorrection fields of who designated ``target`` and what they were shown (the
    human expert's ``meta``; an oracle's or a replay's target has only its source)."""
    meta = target.get("meta", {}) or {}
    candidates = tuple(
        s.ExpertCandidate(
            number=int(c["number"]),
            pose=_pose(c["tip_px"], c["d_px"]),
            daughter=str(c.get("way", "")),
            theta_deg=float(c.get("theta_deg", 0.0)),
            side=int(c.get("side", 0)),
        )
        for c in meta.get("candidates", ())
    )
    return {
        "designated_by": str(meta.get("designated_by", target.get("source", ""))),
        "designation": str(meta.get("designation", "")),
        "candidate": int(meta.get("candidate", 0)),
        "candidates": candidates,
        "decision_wall_s": float(meta.get("decision_wall_s", 0.0)),
        "view": str(meta.get("view", "")),
    }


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
        pushed_mm=float(record.get("push_mm", 0.0)),  # executed (the target's is requested)
        side=int(summary.get("side", 0)),
        side_final=int(summary.get("side_final", 0)),
        encoder_start_deg=_finite(summary.get("encoder_start_deg")),
        encoder_final_deg=_finite(summary.get("encoder_final_deg")),
        **_designation(record.get("target", {})),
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
                fuzzy_rotation_deg=float(fz.get("rotation_deg", 0.0)),
                pose=_pose(
                    after.get("tip_px"), after.get("bend_offset_px", 0.0), after.get("heading")
                ),
                encoder_deg=_finite(it.get("encoder_deg")),
                side_estimate=int(it.get("side_estimate", 0)),
            )
        )
    return correction, fuzzy_steps


def bifurcation_error(
    record: dict[str, Any], *, step: int = 0, sim_time_s: float = 0.0
) -> s.BifurcationError:
    """The deviation from the expert pose a correction left at its junction (magnitudes).

    ``e_rot_px`` is |D_target - D_final| (px, the paper's e_rot); ``step`` and ``sim_time_s``
    (s) are those of the step the correction ran in."""
    summary = record["summary"]
    junction = record.get("junction", {})
    target = record.get("target", {})
    final = summary.get("final_pose", {}) or {}
    d_final = float(final.get("bend_offset_px", math.nan))
    return s.BifurcationError(
        bifurcation=str(junction.get("key") or junction.get("vessel", "")),
        e_trans_mm=10.0 * abs(float(summary["e_trans_cm"])),
        e_rot_deg=abs(float(summary["e_rot_deg"])),
        kind=s.ERROR_CORRECTION,
        e_trans_px=abs(float(summary.get("e_trans_px", math.nan))),
        e_rot_px=abs(float(summary.get("d_target_px", math.nan)) - d_final),
        step=step,
        sim_time_s=sim_time_s,
        entered=str(record.get("entered", "")),
        daughter=str(target.get("daughter", "")),
        intended=bool(record.get("entered_intended", False)),
        source=K.SOURCE_FUZZY,
        target=_pose(summary["p_target_px"], summary["d_target_px"]),
        actual=_pose(final.get("tip_px"), final.get("bend_offset_px", 0.0), final.get("heading")),
    )


def crossing_errors(
    crossings: list[dict[str, Any]], *, step: int, sim_time_s: float
) -> list[s.BifurcationError]:
    """The errors :class:`~cathlog.control.crossing.MeasureCrossings` measured in one step
    (``info["bifurcation_crossings"]``), as recorded; signed, see the schema."""
    out = []
    for c in crossings:
        target, actual = c["target"], c["actual"]
        out.append(
            s.BifurcationError(
                bifurcation=str(c["bifurcation"]),
                e_trans_mm=float(c["e_trans_mm"]),
                e_rot_deg=float(c["e_rot_deg"]),
                kind=s.ERROR_CROSSING,
                e_trans_px=float(c["e_trans_px"]),
                e_rot_px=float(c["e_rot_px"]),
                step=step,
                sim_time_s=sim_time_s,
                entered=str(c.get("entered", "")),
                daughter=str(c.get("daughter", "")),
                intended=bool(c.get("intended", False)),
                source=str(c.get("source", "")),
                compare_at=str(c.get("compare_at", "")),
                target=_pose(target["tip_px"], target["bend_offset_px"]),
                actual=_pose(actual["tip_px"], actual["bend_offset_px"], actual.get("heading")),
            )
        )
    return out
