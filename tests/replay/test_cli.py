"""`cathlog replay`: outputs, exit status, and one clear error for each kind of bad input."""

from __future__ import annotations

import csv
import json

import pytest

from cathlog.cli import main
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.replay.load import sha256_file
from cathlog.replay.output import read_replay
from tests.replay.edit import rewrite


def _replay(capsys, *args) -> tuple[int, str, str]:
    status = main(["replay", *map(str, args)])
    out = capsys.readouterr()
    return status, out.out, out.err


def test_actions_replay_writes_its_files_and_never_touches_the_source(
    expert_recording, tmp_path, capsys
):
    before = sha256_file(expert_recording)
    status, out, _ = _replay(capsys, expert_recording, "--mode", "actions", "--out", tmp_path)
    assert status == 0
    assert out.count(": identical") == 2 and "2 of 2 episodes identical" in out
    assert sha256_file(expert_recording) == before
    saved = json.loads((tmp_path / "replay-config.json").read_text())
    assert saved["mode"] == "actions" and saved["source_sha256"] == before
    rows = list(csv.DictReader(open(tmp_path / "actions.csv")))
    assert [r["verdict"] for r in rows] == ["identical", "identical"]
    meta = reader.read_info(tmp_path / "replay.mcap").metadata[s.META_REPLAY]
    assert meta[s.KEY_REPLAY_SOURCE_SHA256] == before and meta[s.KEY_REPLAY_MODE] == "actions"
    # a second replay into the same folder needs --overwrite
    status, _, err = _replay(capsys, expert_recording, "--out", tmp_path)
    assert status == 2 and "already exists; pass --overwrite" in err
    assert _replay(capsys, expert_recording, "--out", tmp_path, "--overwrite")[0] == 0


def test_a_differing_episode_makes_the_exit_status_non_zero(expert_recording, tmp_path, capsys):
    def edit(topic: str, data: bytes) -> bytes:
        if topic == s.TOPIC_STEP:
            msg = s.StepProto.FromString(data)
            if msg.episode == 0 and msg.step == 2:
                msg.observation[0] += 0.5
            return msg.SerializeToString()
        return data

    tampered = rewrite(expert_recording, tmp_path / "tampered.mcap", message=edit)
    status, out, _ = _replay(capsys, tampered, "--out", tmp_path / "out", "--episode", 0)
    assert status == 1
    assert "differs at step 2, observation.tip_x" in out and "1 differ" in out


def test_perception_and_correction_replays_write_their_reports(expert_recording, tmp_path, capsys):
    status, out, _ = _replay(
        capsys, expert_recording, "--mode", "perception", "--out", tmp_path / "p", "--episode", 1
    )
    assert status == 0 and "poses identical" in out and "tip-truth" in out
    assert (tmp_path / "p" / "perception.png").stat().st_size > 10_000
    rows = list(csv.DictReader(open(tmp_path / "p" / "perception.csv")))
    assert [r["episode"] for r in rows] == ["1", "all"]
    diffs = read_replay(tmp_path / "p" / "replay.mcap", s.TOPIC_REPLAY_PERCEPTION_DIFF)
    copies = reader.read_perception(tmp_path / "p" / "replay.mcap")
    assert len(diffs) == len(copies) > 0 and diffs.identical.all()
    frames = list(reader.iter_frames(tmp_path / "p" / "replay.mcap", episode=1))
    assert len(frames) == len(diffs)  # the frames were copied beside the replayed skeletons

    fuzzy = tmp_path / "fuzzy.json"
    fuzzy.write_text(json.dumps({"out_trans_centers_mm": [-6, -3, 0, 3, 6]}))
    args = (expert_recording, "--mode", "correction", "--out", tmp_path / "c")
    status, out, _ = _replay(capsys, *args)
    assert status == 0 and "0 commands differ" in out
    status, out, _ = _replay(capsys, *args, "--overwrite", "--fuzzy-config", fuzzy)
    assert status == 1 and "commands differ" in out and "translation_mm" in out
    rows = list(csv.DictReader(open(tmp_path / "c" / "correction.csv")))
    assert any(r["differs"] == "True" for r in rows)


def test_an_unknown_schema_version_gets_one_error(expert_recording, tmp_path, capsys):
    def newer(name: str, values: dict) -> dict:
        if name == s.META_RECORDING:
            return {**values, s.KEY_SCHEMA_VERSION: "cathlog.record/9"}
        return values

    future = rewrite(expert_recording, tmp_path / "future.mcap", metadata=newer)
    status, _, err = _replay(capsys, future, "--out", tmp_path / "out")
    assert status == 2
    assert "schema version 'cathlog.record/9'" in err and len(err.strip().splitlines()) == 1


def test_a_missing_episode_names_the_ones_there_are(expert_recording, tmp_path, capsys):
    status, _, err = _replay(capsys, expert_recording, "--episode", 0, 7, "--out", tmp_path)
    assert status == 2
    assert "no complete episode 7" in err and "episodes 0-1" in err
    assert not (tmp_path / "replay.mcap").exists()


def test_a_phantom_attachment_that_no_longer_parses(expert_recording, tmp_path, capsys):
    def older(name: str, data: bytes) -> bytes:
        return data.replace(b'"cathlog.phantom/1"', b'"cathlog.phantom/0"')

    stale = rewrite(expert_recording, tmp_path / "stale.mcap", attachment=older)
    status, _, err = _replay(capsys, stale, "--out", tmp_path / "a", "--episode", 0)
    assert status == 2
    assert "phantom attachment 'renal.json'" in err and "--phantom PATH" in err
    # the fix the message names works
    status, out, _ = _replay(
        capsys, stale, "--out", tmp_path / "b", "--episode", 0, "--phantom", "renal"
    )
    assert status == 0 and "1 of 1 episodes identical" in out


def test_perception_without_frames_is_refused(frameless_recording, tmp_path, capsys):
    status, _, err = _replay(capsys, frameless_recording, "--mode", "perception", "--out", tmp_path)
    assert status == 2 and "holds no camera frames" in err
    assert not (tmp_path / "replay.mcap").exists()  # nothing half-written is left


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("--segmenter", "threshold"), "--segmenter applies to --mode perception only"),
        (("--mode", "correction", "--perception-config", "x.json"), "applies to --mode perc"),
        (("--mode", "correction", "--fuzzy-config", "nope.json"), "nope.json: no such file"),
        (("--tolerance", "-1"), "--tolerance must be a finite number >= 0"),
        (("--mode", "perception", "--segmenter", "unet"), "--segmenter must be 'threshold'"),
        (("--episode", "-2"), "--episode takes episode numbers >= 0"),
    ],
)
def test_a_wrong_flag_names_itself(expert_recording, tmp_path, capsys, args, match):
    status, _, err = _replay(capsys, expert_recording, "--out", tmp_path, *args)
    assert status == 2 and match in err


def test_a_folder_or_a_file_that_is_not_mcap(tmp_path, capsys):
    (tmp_path / "run-00000.mcap").write_bytes(b"")
    status, _, err = _replay(capsys, tmp_path, "--out", tmp_path / "o")
    assert status == 2 and "is a folder" in err and "split run" in err
    status, _, err = _replay(capsys, tmp_path / "run-00000.mcap", "--out", tmp_path / "o")
    assert status == 2 and "not an MCAP file" in err
