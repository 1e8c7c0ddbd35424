"""`cathlog convert`: flags, selections, bad input and interrupted conversions."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from mcap.writer import Writer

from cathlog import cli
from cathlog import constants as K
from cathlog.datasets import (
    ConvertConfig,
    convert,
    dataset_info,
    load_expert_transitions,
    load_transitions,
)
from cathlog.errors import ConfigError, DatasetError
from cathlog.record import schema as s
from tests.datasets.conftest import DATA, Ep, make_recording
from tests.testpoints import Hold

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[2]


def _convert(capsys, *args: str) -> tuple[int, str]:
    code = cli.main(["convert", "--quiet", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def _leftovers(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f".{out.name}.partial-*"))


def test_convert_verb_summary_and_existing_output(recording, tmp_path, capsys):
    out = tmp_path / "ds"
    code, text = _convert(capsys, recording, "--out", out, "--images", "none")
    assert code == 0 and "converted 3 episodes, 14 frames" in text and str(out) in text
    assert json.loads((out / "convert-config.json").read_text())["images"] == "none"

    code, text = _convert(capsys, recording, "--out", out, "--select", "success")
    assert code == 2 and f"dataset folder {out} already exists; pass --overwrite" in text
    assert dataset_info(out)["episodes"] == 3  # untouched

    code, text = _convert(capsys, recording, "--out", out, "--select", "success", "--overwrite")
    assert code == 0 and "converted 2 episodes" in text
    assert dataset_info(out)["episodes"] == 2 and not _leftovers(out)


def test_overwrite_never_replaces_a_folder_of_recordings(recording, tmp_path, capsys):
    folder = recording.parent
    code, text = _convert(capsys, recording, "--out", folder, "--overwrite")
    assert code == 2 and "holds the recording" in text
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    code, text = _convert(capsys, recording, "--out", other, "--overwrite")
    assert code == 2 and "is not a LeRobot dataset" in text
    assert (other / "keep.txt").read_text() == "mine" and recording.is_file()


@pytest.mark.parametrize(
    ("select", "episodes", "frames"),
    [("all", 3, 14), ("success", 2, 9), ("expert", 2, 9), ("interventions", 2, 2)],
)
def test_selections(recording, tmp_path, select, episodes, frames):
    out = tmp_path / select
    config = ConvertConfig((str(recording),), str(out), select=select, images="none")
    result = convert(config)
    assert (result.episodes, result.frames) == (episodes, frames)
    info = dataset_info(out)
    assert (info["episodes"], info["frames"], info["select"]) == (episodes, frames, select)
    t = load_transitions(out)
    if select == "interventions":
        assert t.is_intervention.all()
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        ds = LeRobotDataset("local/cathlog", root=out)
        assert [int(ds[i][K.LR_RECORDED_STEP]) for i in range(len(ds))] == [2, 2]
        # s' is the recorded next state, not the next frame of the short episode
        np.testing.assert_array_equal(t.next_observations[0], load_all(recording, tmp_path)[3])
    if select == "expert":  # whole episodes: policy steps stay as context
        assert (~t.is_intervention).sum() == 7
        assert [e["recorded_episode"] for e in info["episode_sources"]] == [0, 2]


def load_all(recording: Path, tmp_path: Path) -> np.ndarray:
    out = tmp_path / "all-for-reference"
    if not out.exists():
        convert(ConvertConfig((str(recording),), str(out), images="none", progress=False))
    return load_transitions(out).observations


def test_selection_that_keeps_nothing_is_an_error_and_writes_nothing(tmp_path):
    rec = make_recording(tmp_path / "r.mcap", (Ep(success=False),))
    out = tmp_path / "ds"
    with pytest.raises(DatasetError, match="matches --select success"):
        convert(ConvertConfig((str(rec),), str(out), select="success", images="none"))
    assert not out.exists() and not _leftovers(out)


def test_truncated_recording_names_the_file_and_suggests_recover(tmp_path, capsys):
    rec = make_recording(tmp_path / "cut.mcap", end=False)
    before = hashlib.sha256(rec.read_bytes()).hexdigest()
    out = tmp_path / "ds"
    code, text = _convert(capsys, rec, "--out", out)
    assert code == 2 and str(rec) in text
    assert "cathlog recover" in text and "--recover" in text
    assert not out.exists() and not _leftovers(out)

    code, text = _convert(capsys, rec, "--out", out, "--recover", "--images", "image")
    assert code == 0 and "converted 3 episodes, 14 frames" in text
    assert hashlib.sha256(rec.read_bytes()).hexdigest() == before  # never touched
    [src] = dataset_info(out)["sources"]
    assert src["file"] == "cut.mcap" and src["sha256"] == before
    assert src["recovered"]["episodes_kept"] == 3 and src["recovered"]["episodes_dropped"] == 1
    assert not list(tmp_path.glob("*.recovered.mcap"))  # the rewrite lived in the staging


def _mcap(path: Path, metadata: dict[str, dict[str, str]]) -> Path:
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        for name, data in metadata.items():
            w.add_metadata(name, data)
        w.finish()
    return path


def test_files_that_are_not_cathlog_recordings(tmp_path, capsys):
    text_file = tmp_path / "notes.mcap"
    text_file.write_text("not a recording\n")
    other = _mcap(tmp_path / "other.mcap", {"robot": {"name": "arm"}})
    future = _mcap(
        tmp_path / "future.mcap", {s.META_RECORDING: {s.KEY_SCHEMA_VERSION: "cathlog.record/9"}}
    )
    out = tmp_path / "ds"
    for path, message in [
        (text_file, "is not an MCAP file"),
        (other, "not a cathlog recording"),
        (future, "schema version 'cathlog.record/9'"),
        (tmp_path / "missing.mcap", "does not exist"),
    ]:
        code, text = _convert(capsys, path, "--out", out)
        assert code == 2 and str(path) in text and message in text, text
        assert text.count("error:") == 1
    assert not out.exists() and not _leftovers(out)


def test_recordings_that_do_not_belong_in_one_dataset(tmp_path, capsys):
    a = make_recording(tmp_path / "a.mcap")
    renamed = (*K.OBS_NAMES[:-1], "time_left")
    b = make_recording(tmp_path / "b.mcap", names={s.KEY_OBS_NAMES: renamed})
    doc = json.loads((DATA / "example-y.json").read_text())
    doc["name"] = "example-z"
    phantom = tmp_path / "example-z.json"
    phantom.write_text(json.dumps(doc))
    c = make_recording(tmp_path / "c.mcap", phantom=phantom)
    out = tmp_path / "ds"
    code, text = _convert(capsys, a, b, "--out", out)
    assert code == 2 and "a.mcap" in text and "b.mcap" in text
    assert "'step_fraction'" in text and "'time_left'" in text
    code, text = _convert(capsys, a, c, "--out", out)
    assert code == 2 and "'example-y'" in text and "'example-z'" in text
    assert not out.exists()
    # same names and phantom: one dataset, episodes of both files in order
    d = make_recording(tmp_path / "d.mcap", (Ep(length=3),))
    code, text = _convert(capsys, a, d, "--out", out, "--images", "none")
    assert code == 0 and "converted 4 episodes, 17 frames" in text
    assert [x["file"] for x in dataset_info(out)["sources"]] == ["a.mcap", "d.mcap"]


def test_recording_without_frames_needs_images_none(tmp_path, capsys):
    rec = make_recording(tmp_path / "r.mcap", frame_every=0)
    code, text = _convert(capsys, rec, "--out", tmp_path / "ds")
    assert code == 2 and "--images none" in text and str(rec) in text


@pytest.mark.parametrize(
    ("kwargs", "flag"),
    [
        ({"select": "best"}, "--select"),
        ({"images": "png"}, "--images"),
        ({"repo_id": "no-slash"}, "--repo-id"),
        ({"fps": 0}, "--fps"),
        ({"image_scale": 1.5}, "--image-scale"),
        ({"sources": ()}, "recording"),
    ],
)
def test_config_errors_name_the_flag(kwargs, flag):
    with pytest.raises(ConfigError, match=flag):
        ConvertConfig(**{"sources": ("r.mcap",), "out": "ds", **kwargs})


def test_expert_data_for_gail(tmp_path):
    demo = make_recording(tmp_path / "demo.mcap", policy="expert")
    convert(ConvertConfig((str(demo),), str(tmp_path / "demo"), images="none"))
    assert len(load_expert_transitions(tmp_path / "demo").rewards) == 14  # every step

    eil = make_recording(tmp_path / "sac.mcap", policy="sac.zip")
    convert(ConvertConfig((str(eil),), str(tmp_path / "eil"), images="none"))
    info = dataset_info(tmp_path / "eil")["expert"]
    assert not info["demonstration"] and info["has_expert_data"]
    t = load_expert_transitions(tmp_path / "eil", as_torch=True)
    assert len(t.rewards) == 2 and bool(t.is_intervention.all())

    plain = make_recording(tmp_path / "h.mcap", (Ep(corrected=()),), policy="heuristic")
    convert(ConvertConfig((str(plain),), str(tmp_path / "plain"), images="none"))
    assert not dataset_info(tmp_path / "plain")["expert"]["has_expert_data"]
    with pytest.raises(DatasetError, match=r"no expert data.*\['heuristic'\]"):
        load_expert_transitions(tmp_path / "plain")


def test_loading_what_is_not_a_cathlog_dataset(tmp_path, recording):
    with pytest.raises(DatasetError, match="not a LeRobot dataset"):
        load_transitions(tmp_path / "nowhere")
    out = tmp_path / "ds"
    convert(ConvertConfig((str(recording),), str(out), images="none"))
    (out / "meta" / "cathlog.json").unlink()
    with pytest.raises(DatasetError, match="not one cathlog converted"):
        dataset_info(out)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_interrupted_conversion_leaves_no_dataset(tmp_path, sig):
    rec = make_recording(tmp_path / "long.mcap", tuple(Ep(length=8) for _ in range(60)))
    out = tmp_path / "ds"
    # the conversion stops after LeRobot has saved its first episode into the staging folder
    hold = Hold(tmp_path, "convert.episode-saved")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1", **hold.env}
    proc = subprocess.Popen(
        [sys.executable, "-m", "cathlog.cli", "convert", str(rec), "--out", str(out),
         "--images", "image", "--quiet"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    hold.wait(alive=lambda: proc.poll() is None)
    assert _leftovers(out) and not out.exists()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert not out.exists()
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and b"interrupted" in err
        assert not _leftovers(out)  # removed on the way out
    else:
        assert _leftovers(out)  # a kill leaves the hidden staging folder, never `out`
        small = make_recording(tmp_path / "small.mcap", (Ep(),))
        convert(ConvertConfig((str(small),), str(out), images="none", progress=False))
        assert not _leftovers(out)  # the next conversion to `out` cleans it up
        assert dataset_info(out)["episodes"] == 1


def test_same_recordings_same_dataset_and_a_file_named_twice_counts_once(recording, tmp_path):
    first, second = tmp_path / "one", tmp_path / "two"
    convert(ConvertConfig((str(recording),), str(first), images="image"))
    both = (str(recording), str(recording.parent))  # the file and its run folder
    result = convert(ConvertConfig(both, str(second), images="image"))
    assert result.episodes == 3
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(second) for p in second.rglob("*") if p.is_file())
    import pyarrow.parquet as pq

    for rel in files:
        if rel.suffix == ".parquet":  # equal tables (HF datasets' fingerprint is per run)
            assert pq.read_table(first / rel).equals(pq.read_table(second / rel)), rel
        elif rel.name not in ("cathlog.json", "convert-config.json"):  # they name the sources
            assert (first / rel).read_bytes() == (second / rel).read_bytes(), rel
    info = dataset_info(first)
    assert (
        info["sources"][0]["phantom_sha256"]
        == hashlib.sha256((DATA / "example-y.json").read_bytes()).hexdigest()
    )
