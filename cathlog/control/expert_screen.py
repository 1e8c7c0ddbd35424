"""The view a human expert works from at a junction: one annotated image (OpenCV drawing).

::

    +-------------------------------------+--------------------------+
    | the current frame, zoomed on the    | the roadmap: vessels by  |
    | junction; every candidate drawn on  | name, the route, the     |
    | it in its own colour: its catheter, | target, the junction and |
    | its predicted tip (numbered ring)   | the zoomed area          |
    | and bend direction (arrow)          +--------------------------+
    |                                     | legend: N  enters WAY  D |
    +-------------------------------------+--------------------------+

:func:`junction_view` draws it (BGR uint8); :func:`write_view` writes it as PNG where the
prompt tells the person (a contact sheet that works without a display). Candidates that enter
the route's next vessel are marked ``*`` in the legend, so the person does not have to know
the anatomy by heart; the colours come from a fixed palette, the same number always the same
colour.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cathlog.control.expert_input import Prompt

# BGR, distinct on a gray frame; candidate k gets PALETTE[(k - 1) % len]
PALETTE = (
    (0, 0, 255),
    (0, 200, 0),
    (255, 80, 0),
    (0, 200, 255),
    (255, 0, 255),
    (255, 255, 0),
    (0, 120, 255),
    (160, 0, 255),
)
ZOOM_W, ZOOM_H = 720, 540  # the zoomed frame panel, px
SIDE_W = 400  # the roadmap and legend column, px
FONT = cv2.FONT_HERSHEY_SIMPLEX


def colour(number: int) -> tuple[int, int, int]:
    return PALETTE[(number - 1) % len(PALETTE)]


def _crop_box(shape: tuple[int, ...], centre: np.ndarray, size: tuple[int, int]):
    """(x0, y0, w, h): a box of about ``size`` (w, h) px around ``centre`` inside the image,
    with the zoom panel's aspect ratio."""
    h_img, w_img = shape[:2]
    w = min(size[0], w_img)
    h = min(round(w * ZOOM_H / ZOOM_W), h_img)
    x0 = int(np.clip(centre[0] - w / 2, 0, w_img - w))
    y0 = int(np.clip(centre[1] - h / 2, 0, h_img - h))
    return x0, y0, w, h


def _label(img, text, org, col, scale=0.6, thick=1):
    x, y = int(org[0]), int(org[1])
    cv2.putText(img, text, (x, y), FONT, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), FONT, scale, col, thick, cv2.LINE_AA)


def _zoom_panel(prompt: Prompt, frame: np.ndarray, target_px: np.ndarray | None) -> np.ndarray:
    """The current frame around the junction, scaled up, with every candidate drawn."""
    pts = [np.asarray(prompt.junction.point_px, float), np.asarray(prompt.tip_px, float)]
    pts += [c.tip_px for c in prompt.candidates]
    centre = np.mean(pts, axis=0)
    span = np.ptp(np.asarray(pts), axis=0).max() if len(pts) > 1 else 0.0
    want = int(max(160, 3 * span))
    x0, y0, w, h = _crop_box(frame.shape, centre, (want, int(want * ZOOM_H / ZOOM_W)))
    crop = frame[y0 : y0 + h, x0 : x0 + w]
    panel = cv2.resize(crop, (ZOOM_W, ZOOM_H), interpolation=cv2.INTER_LINEAR)
    panel = cv2.cvtColor(panel, cv2.COLOR_GRAY2BGR) if panel.ndim == 2 else panel.copy()
    sx, sy = ZOOM_W / w, ZOOM_H / h

    def to_panel(p):
        return round((p[0] - x0) * sx), round((p[1] - y0) * sy)

    jx, jy = to_panel(prompt.junction.point_px)
    cv2.drawMarker(panel, (jx, jy), (255, 255, 255), cv2.MARKER_CROSS, 28, 2)
    _label(panel, "junction", (jx + 10, jy + 24), (255, 255, 255), 0.5)
    for c in prompt.candidates:
        col = colour(c.number)
        line = np.array([to_panel(p) for p in c.catheter_px[-40:]], np.int32)
        if len(line) > 1:
            cv2.polylines(panel, [line], False, col, 2, cv2.LINE_AA)
        tip = to_panel(c.tip_px)
        # tip_direction is x right, y up: the image's y goes down
        d = np.asarray(c.tip_direction, float)
        head = (int(tip[0] + 40 * d[0]), int(tip[1] - 40 * d[1]))
        cv2.arrowedLine(panel, tip, head, col, 2, cv2.LINE_AA, tipLength=0.35)
        cv2.circle(panel, tip, 13, col, 2, cv2.LINE_AA)
        _label(panel, str(c.number), (tip[0] - 6, tip[1] + 6), col, 0.6, 2)
        _label(panel, c.way, (head[0] + 4, head[1]), col, 0.5)
    now = to_panel(prompt.tip_px)
    cv2.circle(panel, now, 6, (255, 255, 255), -1, cv2.LINE_AA)
    _label(panel, "tip now", (now[0] + 10, now[1] - 10), (255, 255, 255), 0.5)
    if target_px is not None and x0 <= target_px[0] < x0 + w and y0 <= target_px[1] < y0 + h:
        t = to_panel(target_px)
        cv2.drawMarker(panel, t, (0, 255, 255), cv2.MARKER_STAR, 24, 2)
    _label(
        panel,
        f"episode {prompt.episode}  {prompt.junction.key}  D now {prompt.d_px:+.1f} px",
        (10, 24),
        (255, 255, 255),
        0.6,
    )
    return panel, (x0, y0, w, h)


def _roadmap_panel(env, prompt: Prompt, box, route: list[str]) -> np.ndarray:
    """The roadmap with the vessels named, the route bold, the target and the zoomed area."""
    base = env.unwrapped
    roadmap = base.camera.roadmap()
    h_img, w_img = roadmap.shape[:2]
    height = round(SIDE_W * h_img / w_img)
    panel = cv2.cvtColor(cv2.resize(roadmap, (SIDE_W, height)), cv2.COLOR_GRAY2BGR)
    s = SIDE_W / w_img
    for vessel_id, vessel in base.phantom.vessels.items():
        pts = np.array([base.camera.to_px(p) * s for p in vessel.points], np.int32)
        on_route = vessel_id in route
        cv2.polylines(panel, [pts], False, (0, 200, 0) if on_route else (90, 90, 90), 2)
        mid = pts[len(pts) // 2]
        _label(panel, vessel_id, (mid[0] + 4, mid[1]), (255, 255, 255), 0.4)
    target = base.camera.to_px(base.phantom.target_point) * s
    cv2.drawMarker(panel, tuple(int(v) for v in target), (0, 255, 255), cv2.MARKER_STAR, 18, 2)
    _label(panel, f"target: {prompt.target_vessel}", (6, height - 8), (0, 255, 255), 0.5)
    x0, y0, w, h = box
    cv2.rectangle(
        panel,
        (int(x0 * s), int(y0 * s)),
        (int((x0 + w) * s), int((y0 + h) * s)),
        (255, 255, 255),
        1,
    )
    tip = np.asarray(prompt.tip_px) * s
    cv2.circle(panel, (int(tip[0]), int(tip[1])), 4, (255, 255, 255), -1)
    return panel


def _legend(prompt: Prompt, route: list[str], height: int) -> np.ndarray:
    panel = np.full((height, SIDE_W, 3), 30, np.uint8)
    _label(panel, "key  enters          D px   side", (10, 24), (220, 220, 220), 0.55)
    lean = {1: "towards", -1: "away", 0: ""}
    for i, c in enumerate(prompt.candidates):
        y = 52 + 28 * i
        mark = "*" if c.way in route and c.way != prompt.junction.vessel else " "
        text = f"{c.number}{mark}   {c.way:<14} {c.d_px:+6.1f}  {lean[c.side]}"
        _label(panel, text, (10, y), colour(c.number), 0.55)
    y = 52 + 28 * len(prompt.candidates) + 10
    _label(panel, "* enters the route's next vessel", (10, y), (200, 200, 200), 0.45)
    _label(panel, "press 1-9: pick   t: type a pose   s: skip", (10, y + 24), (200, 200, 200), 0.45)
    return panel


def junction_view(env, prompt: Prompt, frame: np.ndarray) -> np.ndarray:
    """The annotated view of one junction (module docstring), BGR uint8 (H, W, 3).

    ``env``: the BifurcationNavEnv (its roadmap, phantom and camera); ``frame``: the current
    camera image (H, W) uint8."""
    base = env.unwrapped
    route = base.phantom.route()
    target_px = base.camera.to_px(base.phantom.target_point)
    zoom, box = _zoom_panel(prompt, frame, target_px)
    roadmap = _roadmap_panel(base, prompt, box, route)
    legend = _legend(prompt, route, max(ZOOM_H - roadmap.shape[0], 60))
    side = np.vstack([roadmap, legend])
    if side.shape[0] < zoom.shape[0]:
        pad = np.full((zoom.shape[0] - side.shape[0], SIDE_W, 3), 30, np.uint8)
        side = np.vstack([side, pad])
    if zoom.shape[0] < side.shape[0]:
        pad = np.full((side.shape[0] - zoom.shape[0], ZOOM_W, 3), 30, np.uint8)
        zoom = np.vstack([zoom, pad])
    return np.hstack([zoom, side])


def write_view(path: str | Path, image: np.ndarray) -> Path:
    """Write the view as PNG (folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), image)
    return path
