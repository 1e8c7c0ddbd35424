"""cathlog.fileio: one hash, one atomic JSON write, one rule for a folder's recordings."""

from __future__ import annotations

import hashlib
import json

from cathlog.analysis.runs import find_recordings
from cathlog.datasets.recordings import recording_files as convert_files
from cathlog.fileio import recording_files, sha256_file, write_json_atomic
from cathlog.record import reader


def test_sha256_file_is_the_hash_of_the_bytes(tmp_path):
    path = tmp_path / "f.bin"
    data = bytes(range(256)) * 5000  # more than one block
    path.write_bytes(data)
    assert sha256_file(path, block=4096) == hashlib.sha256(data).hexdigest()


def test_write_json_atomic_replaces_the_file_and_leaves_nothing_beside_it(tmp_path):
    path = tmp_path / "a.json"
    write_json_atomic(path, {"x": 1})
    write_json_atomic(path, {"x": 2, "p": tmp_path})
    assert json.loads(path.read_text()) == {"x": 2, "p": str(tmp_path)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def _folder(tmp_path):
    run = tmp_path / "run"
    (run / "sub").mkdir(parents=True)
    for name in ("run.mcap", "run.recovered.mcap", "other.mcap", "sub/deep.mcap", "notes.txt"):
        (run / name).write_bytes(b"")
    return run


def test_a_recovered_file_stands_for_its_original_in_a_folder(tmp_path):
    run = _folder(tmp_path)
    assert [p.name for p in recording_files(run)] == ["other.mcap", "run.recovered.mcap"]
    deep = recording_files(run, recursive=True)
    assert [p.relative_to(run).as_posix() for p in deep] == [
        "other.mcap",
        "run.recovered.mcap",
        "sub/deep.mcap",
    ]


def test_convert_report_and_the_reader_read_a_folder_the_same_way(tmp_path):
    run = _folder(tmp_path)
    expected = [run / "other.mcap", run / "run.recovered.mcap"]
    assert reader.recording_files(run) == expected
    assert convert_files([run]) == expected
    report = sorted(f for group in find_recordings([run]) for f in group)
    assert report == sorted(p.resolve() for p in [*expected, run / "sub" / "deep.mcap"])
    # a file named by its path is read as named, recovered or not
    assert reader.recording_files(run / "run.mcap") == [run / "run.mcap"]
