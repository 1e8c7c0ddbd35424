"""``convert --overwrite`` deletes only what a conversion wrote: the files meta/cathlog.json
lists, or LeRobot's exact layout; any other file is listed and nothing is deleted."""

from __future__ import annotations

import json

import pytest

from cathlog import cli
from cathlog.datasets import ConvertConfig, convert
from cathlog.datasets.convert import CATHLOG_META
from cathlog.errors import DatasetError
from tests.datasets.conftest import make_recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return make_recording(tmp_path_factory.mktemp("rec") / "run.mcap")


def _convert(recording, out, overwrite=False):
    return convert(
        ConvertConfig(
            sources=(str(recording),),
            out=str(out),
            images="none",
            overwrite=overwrite,
            progress=False,
        )
    )


def test_a_dataset_lists_its_own_files_and_overwrite_replaces_it(recording, tmp_path):
    out = tmp_path / "ds"
    _convert(recording, out)
    listed = json.loads((out / CATHLOG_META).read_text())["files"]
    assert "meta/info.json" in listed and CATHLOG_META in listed and "convert-config.json" in listed
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert on_disk == sorted(listed)
    _convert(recording, out, overwrite=True)  # only its own files: replaced
    assert (out / "meta" / "info.json").is_file()


def test_a_file_a_user_added_makes_overwrite_refuse_and_keeps_everything(
    recording, tmp_path, capsys
):
    out = tmp_path / "ds"
    _convert(recording, out)
    (out / "notes.txt").write_text("my notes")
    (out / "meta" / "extra.json").write_text("{}")
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    code = cli.main(
        ["convert", "--quiet", str(recording), "--out", str(out), "--images", "none", "--overwrite"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "meta/extra.json, notes.txt" in err and "does not list" in err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    assert (out / "notes.txt").read_text() == "my notes"


def test_a_folder_that_only_looks_like_a_dataset_is_never_deleted(recording, tmp_path):
    fake = tmp_path / "fake"
    (fake / "meta").mkdir(parents=True)
    (fake / "meta" / "info.json").write_text("{}")
    (fake / "thesis.tex").write_text("years of work")
    with pytest.raises(DatasetError, match=r"thesis\.tex") as err:
        _convert(recording, fake, overwrite=True)
    assert "meta/info.json" in str(err.value)  # {} is not LeRobot's info.json either
    assert (fake / "thesis.tex").read_text() == "years of work"


def test_a_forged_file_list_is_read_as_untrusted(recording, tmp_path):
    out = tmp_path / "ds"
    _convert(recording, out)
    (out / CATHLOG_META).write_text("[" * 100_000)  # corrupt marker: falls back to the layout
    (out / "mine.csv").write_text("1,2")
    with pytest.raises(DatasetError, match=r"not LeRobot's \(.*mine\.csv"):
        _convert(recording, out, overwrite=True)
    assert (out / "mine.csv").exists()


def test_a_lerobot_dataset_without_cathlogs_list_is_replaced_when_its_layout_is_exact(
    recording, tmp_path
):
    out = tmp_path / "ds"
    _convert(recording, out)
    (out / CATHLOG_META).unlink()  # e.g. written by LeRobot itself
    _convert(recording, out, overwrite=True)
    assert (out / CATHLOG_META).is_file()
