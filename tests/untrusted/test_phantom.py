"""Crafted phantom files: every bound of cathlog.untrusted is one clear PhantomError naming the
file, the field, the limit and the flag; legal large files load fast; names print escaped."""

from __future__ import annotations

import os
import time

import pytest

from cathlog import untrusted
from cathlog.cli import main
from cathlog.errors import PhantomError
from cathlog.sim.phantom import load_phantom, parse_phantom
from tests.untrusted.craft import chain_phantom, mutate, text, y_phantom


def test_the_crafted_y_phantom_is_legal():
    p = parse_phantom(text(y_phantom()), "y.json")
    assert set(p.vessels) == {"trunk", "left", "right"} and p.root == "trunk"


@pytest.mark.parametrize(
    "path, value, limit",
    [
        (("camera", "mm_per_px"), 1e-300, "mm_per_px_min"),
        (("camera", "mm_per_px"), 1e3, "mm_per_px_max"),
        (("camera", "width_px"), 10**6, "camera_px"),
        (("camera", "height_px"), 10**6, "camera_px"),
        (("vessels", 1, "radius"), 1e300, "radius_max_mm"),
        (("vessels", 1, "radius"), 1e-9, "radius_min_mm"),
        (("vessels", 2, "centerline", 1), [1e9, 20.0, 0.0], "view_margin"),
        (("vessels", 2, "centerline", 1), [15.0, 20.0, -1e9], "view_margin"),
    ],
)
def test_values_beyond_a_limit_name_the_field_the_limit_and_the_flag(path, value, limit):
    with pytest.raises(PhantomError) as err:
        parse_phantom(text(mutate(y_phantom(), path, value)), "bad.json")
    message = str(err.value)
    assert message.startswith("bad.json: ")
    assert path[0] in message and f"the limit {limit} = " in message
    assert f"--limit {limit}=VALUE" in message


def test_a_raised_limit_admits_the_file():
    doc = mutate(y_phantom(), ("vessels", 1, "radius"), 150.0)
    with pytest.raises(PhantomError, match="radius_max_mm"):
        parse_phantom(text(doc), "wide.json")
    with untrusted.using(untrusted.Limits(radius_max_mm=200.0)):
        assert parse_phantom(text(doc), "wide.json").vessels["left"].radius(0.0) == 150.0


@pytest.mark.parametrize("width", [0.5, 7, 100.5, True, "960"])
def test_a_camera_side_is_a_whole_number_of_at_least_8_px(width):
    with pytest.raises(PhantomError, match=r"camera.width_px: expected"):
        parse_phantom(text(mutate(y_phantom(), ("camera", "width_px"), width)), "cam.json")


def test_deep_nesting_is_refused_before_parsing_without_recursion_error():
    for depth in (65, 10_000, 1_000_000):
        deep = '{"format": "cathlog.phantom/1", "x": ' + "[" * depth + "]" * depth + "}"
        with pytest.raises(PhantomError, match=rf"JSON nesting: depth {depth + 1} exceeds"):
            parse_phantom(deep, "deep.json")
    # brackets inside strings are not nesting
    doc = y_phantom()
    doc["description"] = "[" * 500 + '\\"{' * 100
    assert parse_phantom(text(doc), "s.json").description == doc["description"]


def test_json_depth_counts_what_json_nests():
    assert untrusted.json_depth('{"a": [1, {"b": "]]]["}], "c\\\\": "\\"["}') == 3
    assert untrusted.json_depth("[]") == 1 and untrusted.json_depth('"[["') == 0


def test_an_integer_of_5000_digits_is_a_clear_error():
    raw = text(y_phantom()).replace('"arc_mm": 10.0', '"arc_mm": ' + "1" * 5000)
    with pytest.raises(PhantomError, match="not readable JSON"):
        parse_phantom(raw, "digits.json")


def test_a_legal_2000_vessel_chain_loads_in_under_a_second():
    raw = text(chain_phantom(2000))
    start = time.process_time()
    phantom = parse_phantom(raw, "chain.json")
    spent = time.process_time() - start  # CPU time: the shared machine's load does not count
    assert len(phantom.vessels) == 2000 and phantom.route()[-1] == "v1999"
    assert spent < 1.0, f"2,000-vessel chain took {spent:.2f} s of CPU"


def test_a_100000_vessel_file_is_refused_by_a_limit_in_well_under_a_second(tmp_path):
    path = tmp_path / "huge.json"
    path.write_text(text(chain_phantom(100_000)))
    start = time.process_time()
    with pytest.raises(PhantomError, match=r"size: \d+ bytes exceeds the limit phantom_bytes"):
        load_phantom(path)
    assert time.process_time() - start < 0.2
    # with the size limit raised on purpose, the vessel count refuses it before any geometry
    with untrusted.using(untrusted.Limits(phantom_bytes=10**9)):
        start = time.process_time()
        with pytest.raises(PhantomError, match="vessels: 100000 vessels exceeds the limit vessels"):
            load_phantom(path)
        assert time.process_time() - start < 2.0


def test_a_cycle_in_a_long_chain_is_found_in_linear_time():
    doc = chain_phantom(5000, step_mm=2.0, per_row=100)
    doc["vessels"][0]["parent"] = "v4999"  # no root, one cycle through every vessel
    start = time.process_time()
    with pytest.raises(PhantomError, match=r"no cycles.*v\d+ -> .*\.\.\."):
        parse_phantom(text(doc), "cycle.json")
    assert time.process_time() - start < 2.0


def test_a_200_mb_phantom_is_refused_without_reading_it(tmp_path):
    path = tmp_path / "big.json"
    with open(path, "wb") as f:
        f.truncate(200_000_000)  # sparse: costs no disk
    start = time.process_time()
    with pytest.raises(PhantomError, match=r"size: 200000000 bytes exceeds the limit"):
        load_phantom(path)
    assert time.process_time() - start < 0.1


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "folder"])
def test_devices_fifos_and_folders_are_refused_before_reading(tmp_path, target, capsys):
    if target == "fifo":
        target = str(tmp_path / "phantom.json")
        os.mkfifo(target)  # no writer: an open that blocked would hang this test
    elif target == "folder":
        target = str(tmp_path)
    with pytest.raises(PhantomError, match="not a regular file"):
        load_phantom(target)
    out = tmp_path / "out.png"
    assert main(["phantom", "show", target, "--out", str(out)]) == 2
    assert "not a regular file" in capsys.readouterr().err and not out.exists()


def test_names_with_control_characters_are_printed_escaped(tmp_path, capsys):
    doc = y_phantom()
    evil = "left\x1b[2J\u202eevil"
    doc["name"] = "name\x1b]0;owned\x07"
    for v in doc["vessels"]:
        if v["id"] == "left":
            v["id"] = evil
    doc["target"]["vessel"] = evil
    path = tmp_path / "evil.json"
    path.write_text(text(doc))
    assert main(["phantom", "show", str(path), "--out", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\u202e" not in out and "\x07" not in out
    assert "left\\x1b[2J\\u202eevil" in out and "name\\x1b]0;owned\\x07" in out
    # and in errors
    doc["vessels"][2]["parent"] = "no\x1bsuch"
    path.write_text(text(doc))
    assert main(["phantom", "show", str(path), "--out", str(tmp_path / "q.png")]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "no\\x1bsuch" in err


def test_the_limit_flag_raises_a_limit_on_any_verb(tmp_path, capsys):
    path = tmp_path / "wide.json"
    path.write_text(text(mutate(y_phantom(), ("vessels", 1, "radius"), 150.0)))
    png = str(tmp_path / "p.png")
    assert main(["phantom", "show", str(path), "--out", png]) == 2
    assert "--limit radius_max_mm=VALUE" in capsys.readouterr().err
    assert main(["phantom", "--limit", "radius_max_mm=200", "show", str(path), "--out", png]) == 0
    assert main(["phantom", "--limit", "radius_max_mm=x", "show", str(path), "--out", png]) == 2
    assert "expected a number" in capsys.readouterr().err
    assert untrusted.limits() == untrusted.Limits()  # raised for that verb only


def test_printable_escapes_and_cuts():
    assert untrusted.printable("a\x1b[31mb\u202ec\n") == "a\\x1b[31mb\\u202ec\\x0a"
    assert untrusted.printable("x" * 300, 10) == "x" * 10 + "..."
    assert untrusted.printable("line\nnext", newlines=True) == "line\nnext"
