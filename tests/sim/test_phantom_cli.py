"""``cathlog phantom list|show``: the built-ins, one line each; a phantom with its junctions."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from cathlog.cli import main
from cathlog.sim.catalog import load_phantom
from cathlog.sim.phantom import builtin_names
from cathlog.sim.phantom_view import describe_phantom, draw_phantom, inspect_phantom

DATA = Path(__file__).resolve().parents[1] / "data"


def test_list_names_every_built_in_once(capsys):
    assert main(["phantom", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == builtin_names()
    assert any("steep: renal_l" in line for line in lines)
    assert main(["phantom", "list", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {r["name"] for r in rows} == set(builtin_names())


def test_show_draws_the_phantom_and_saves_its_junctions(tmp_path, capsys):
    out = tmp_path / "figs" / "renal.png"
    assert main(["phantom", "show", "renal", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "aorta@37.2mm" in text and "shading" in text and "NOT SEEN" not in text
    image = cv2.imread(str(out))
    assert image.shape[1] == 2 * 960 and image.shape[0] > 720  # camera | roadmap, legend
    record = json.loads(Path(f"{out}.json").read_text())
    assert record["config"]["phantom"] == "renal"
    assert len(record["junctions"]) == 4
    assert all(j["distance_mm"] < 6.0 for j in record["junctions"])


def test_show_takes_a_users_file_and_refuses_bad_flags(tmp_path, capsys):
    out = tmp_path / "y.png"
    assert main(["phantom", "show", str(DATA / "example-y.json"), "--out", str(out)]) == 0
    assert out.exists()
    capsys.readouterr()
    assert main(["phantom", "show", "renal", "--out", str(tmp_path / "x.jpg")]) == 2
    assert "--out must name a .png" in capsys.readouterr().err
    assert main(["phantom", "show", "nowhere.json", "--out", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["phantom"])  # a subcommand is required


def test_the_drawing_is_a_function_on_any_loaded_phantom():
    view = inspect_phantom(load_phantom("carotid"))
    assert [c.kind for c in view.checks] == ["shading"] and view.checks[0].seen
    image = draw_phantom(view)
    assert image.ndim == 3 and image.dtype.name == "uint8"
    lines = describe_phantom(view)
    assert any("ica" in line and "away from camera" in line for line in lines)
    steep = describe_phantom(inspect_phantom(load_phantom("renal-steep")))
    assert any("renal_l" in line and "catching its ostium" in line for line in steep)
