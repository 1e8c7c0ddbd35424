"""The expert's recorded poses played back: a :class:`~cathlog.control.expert.ReplayExpert`
from the corrections of one or more MCAP recordings (``cathlog record --policy expert``), and
a :class:`~cathlog.control.replay_expert.DesignationReplay` of a recorded person's
designations (``cathlog train --expert replay:REC``).

It lives in record (which reads MCAP) so that control knows nothing of MCAP.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cathlog.control.expert import Expert, ExpertTarget, ReplayExpert
from cathlog.control.replay_expert import Designation, DesignationReplay
from cathlog.errors import ConfigError
from cathlog.record.reader import read_corrections, read_episodes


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


def designation_replay(paths, **kwargs: Any) -> DesignationReplay:
    """The designations of a recording, several, or a run folder (every ``*.mcap``)."""
    where = str(paths)
    corrections = read_corrections(paths)
    if corrections.empty:
        raise ConfigError(
            f"--expert replay:{where}: the recording holds no expert corrections; record "
            "a run with --expert human (or any EIL run) first"
        )
    episodes = read_episodes(paths)
    digest = {
        (f, int(e)): str(h)
        for f, e, h in zip(
            episodes["file"], episodes["episode"], episodes["phantom_sha256"], strict=True
        )
    }
    rows = corrections.to_dict("records")
    human = [r for r in rows if r.get("expert") == "human"]
    out = []
    for r in human or rows:
        target = ExpertTarget(
            junction=str(r["bifurcation"]),
            d_target_px=float(r["target.bend_offset_px"]),
            p_target_px=np.array([r["target.tip_x_px"], r["target.tip_y_px"]], float),
            daughter=str(r.get("daughter", "")),
            push_mm=float(r.get("push_mm", 0.0)),
            source=DesignationReplay.name,
            side=int(r.get("side", 0) or 0),
            meta={
                "designated_by": f"replay:{r.get('designated_by') or r.get('expert', '')}",
                "designation": str(r.get("designation", "")),
                "candidate": int(r.get("candidate", 0) or 0),
                "replayed_from": f"{r['file']}#episode{int(r['episode'])}",
            },
        )
        out.append(
            Designation(
                phantom_sha256=digest.get((r["file"], int(r["episode"])), ""),
                junction=target.junction,
                start_tip_px=np.array([r["start.tip_x_px"], r["start.tip_y_px"]], float),
                target=target,
            )
        )
    return DesignationReplay(out, **kwargs)
