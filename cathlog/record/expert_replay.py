"""The expert's recorded poses played back: a :class:`~cathlog.control.expert.ReplayExpert`
from the corrections of one or more MCAP recordings (``cathlog record --policy expert``).

It lives in record (which reads MCAP) so that control knows nothing of MCAP.
"""

from __future__ import annotations

from cathlog.control.expert import Expert, ReplayExpert
from cathlog.record.reader import read_corrections


def replay_expert(paths, *, fallback: Expert | None = None) -> ReplayExpert:
    """The corrections of ``paths`` (a recording or several), played back by episode and
    junction; a junction with no record gets ``fallback``'s answer (None: the policy acts)."""
    rows = read_corrections(paths)
    records = [
        {
            "episode": int(r["episode"]),
            "junction": r["bifurcation"],
            "d_target_px": r["target.bend_offset_px"],
            "p_target_px": [r["target.tip_x_px"], r["target.tip_y_px"]],
            "daughter": r.get("daughter", ""),
            "push_mm": r.get("push_mm", 0.0),
            "side": int(r.get("side", 0) or 0),
        }
        for r in rows.to_dict("records")
    ]
    return ReplayExpert(records, fallback=fallback)
