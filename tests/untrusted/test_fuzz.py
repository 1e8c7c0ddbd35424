"""Property-based fuzzing (Hypothesis) of the phantom parser and the recording reader: any
input ends in a result or one CathlogError, never another exception, a hang or a large
allocation. A few hundred examples each; a deadline bounds the time of every example."""

from __future__ import annotations

import json
import os
import tracemalloc

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cathlog.errors import CathlogError
from cathlog.record import reader
from cathlog.sim.phantom import parse_phantom
from tests.record.conftest import record
from tests.untrusted.craft import text, y_phantom

PEAK_BYTES = 200_000_000  # what one example may allocate (Python and numpy, tracemalloc)

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=30,
)


def _paths(doc, prefix=()):
    """Every (key or index) path into a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


PHANTOM_PATHS = [p for p in _paths(y_phantom()) if p]


def _set(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def _bounded(call):
    """Run ``call``: a CathlogError is an answer; any other exception fails; so does a peak
    allocation above PEAK_BYTES."""
    tracemalloc.start()
    try:
        call()
    except CathlogError:
        pass
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < PEAK_BYTES, f"peak allocation {peak / 1e6:.0f} MB"


FUZZ = settings(
    max_examples=300,
    deadline=2000,  # ms per example
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(PHANTOM_PATHS), json_values), min_size=1, max_size=4))
def test_a_phantom_with_any_fields_replaced_is_parsed_or_refused(edits):
    doc = y_phantom()
    for path, value in edits:
        try:
            _set(doc, path, value)
        except (KeyError, IndexError, TypeError):  # an earlier edit replaced a parent
            pass
    _bounded(lambda: parse_phantom(json.dumps(doc), "fuzz.json"))


@FUZZ
@given(st.binary(max_size=2000) | st.text(max_size=2000))
def test_any_bytes_or_text_as_a_phantom_is_refused(data):
    raw = data.decode("utf-8", "replace") if isinstance(data, bytes) else data
    _bounded(lambda: parse_phantom(raw, "fuzz.json"))


@FUZZ
@given(st.integers(0, 10_000), st.text(alphabet='[]{}",:\\0 ', max_size=200))
def test_the_phantom_text_spliced_with_json_punctuation_is_refused_or_parsed(at, junk):
    raw = text(y_phantom())
    at = at % (len(raw) + 1)
    _bounded(lambda: parse_phantom(raw[:at] + junk + raw[at:], "fuzz.json"))


@FUZZ
@given(json_values)
def test_json_depth_is_the_nesting_json_parses(value):
    from cathlog.untrusted import json_depth

    def depth(v):
        if isinstance(v, dict):
            return 1 + max(map(depth, v.values()), default=0)
        if isinstance(v, list):
            return 1 + max(map(depth, v), default=0)
        return 0

    raw = json.dumps(value, allow_nan=True)
    assert json_depth(raw) == depth(value)


@pytest.fixture(scope="module")
def clean_recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzzrec")
    phantom = folder / "y.json"
    phantom.write_text(text(y_phantom()))
    return record(folder / "run.mcap", episodes=2, phantom=phantom)  # a path: a short repr


def _read_everything(path):
    reader.read_info(path)
    reader.read_steps(path)
    reader.read_episodes(path)
    for _ in reader.iter_frames(path):
        pass


damage = st.lists(
    st.tuples(
        st.integers(0, 2**31),
        st.sampled_from(["flip", "zero", "cut", "insert"]),
        st.binary(min_size=1, max_size=64),
    ),
    min_size=1,
    max_size=3,
)


@settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", 150)),
    deadline=5000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(damage)
def test_a_damaged_recording_is_read_or_refused_with_one_error(clean_recording, tmp_path, edits):
    raw = bytearray(clean_recording.read_bytes())
    for where, how, blob in edits:
        at = where % len(raw)
        if how == "flip":
            raw[at : at + len(blob)] = bytes(b ^ 0xFF for b in raw[at : at + len(blob)])
        elif how == "zero":
            raw[at : at + len(blob)] = bytes(len(raw[at : at + len(blob)]))
        elif how == "cut":
            del raw[at:]
            if not raw:
                raw = bytearray(b"\x89")
        else:
            raw[at:at] = blob
    path = tmp_path / "fuzzed.mcap"
    path.write_bytes(bytes(raw))
    _bounded(lambda: _read_everything(path))
