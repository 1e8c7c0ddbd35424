"""Crafted untrusted files, built in the test: phantoms of any size, a shared attack helper."""

from __future__ import annotations

import copy
import json
from typing import Any

CAMERA = {"width_px": 960, "height_px": 720, "mm_per_px": 0.1163, "center_mm": [0.0, 0.0]}


def y_phantom() -> dict[str, Any]:
    """A valid two-branch phantom (a trunk and two children), as a JSON document (a new one
    every call: tests mutate it)."""
    return {
        "format": "cathlog.phantom/1",
        "name": "crafted-y",
        "units": "mm",
        "camera": copy.deepcopy(CAMERA),
        "vessels": [
            {"id": "trunk", "parent": None, "centerline": [[0, -30, 0], [0, 0, 0]], "radius": 3},
            {"id": "left", "parent": "trunk", "centerline": [[0, 0, 0], [-15, 20, 0]], "radius": 2},
            {"id": "right", "parent": "trunk", "centerline": [[0, 0, 0], [15, 20, 0]], "radius": 2},
        ],
        "entry": {"vessel": "trunk"},
        "target": {"vessel": "left", "arc_mm": 10.0, "tolerance_mm": 3.0},
    }


def chain_phantom(n: int, step_mm: float = 5.0, per_row: int = 50) -> dict[str, Any]:
    """A legal chain of ``n`` vessels, each one segment of ``step_mm`` leaving the end of the
    one before, laid out in a zigzag of rows of ``per_row`` that stays inside the view."""

    def point(i: int) -> list[float]:
        row, col = divmod(i, per_row)
        col = col if row % 2 == 0 else per_row - 1 - col
        x = -per_row * step_mm / 2 + col * step_mm
        return [x, 100.0 - row * step_mm, 0.0]

    # consecutive rows join at the turn (same column), so every step is exactly step_mm
    vessels = [
        {
            "id": f"v{i}",
            "parent": None if i == 0 else f"v{i - 1}",
            "centerline": [point(i), point(i + 1)],
            "radius": 1.0,
        }
        for i in range(n)
    ]
    doc = y_phantom()
    doc.update(
        name=f"chain-{n}",
        vessels=vessels,
        entry={"vessel": "v0"},
        target={"vessel": f"v{n - 1}", "arc_mm": step_mm / 2, "tolerance_mm": 1.0},
    )
    return doc


def text(doc: Any) -> str:
    return json.dumps(doc)


def mutate(doc: dict[str, Any], path: tuple, value: Any) -> dict[str, Any]:
    """A deep copy of ``doc`` with the element at ``path`` (keys and indices) set to ``value``."""
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out
