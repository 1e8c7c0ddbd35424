import subprocess
import sys

from cathlog.cli import VERBS, main


def test_help_lists_every_verb():
    out = subprocess.run(
        [sys.executable, "-m", "cathlog.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for verb in VERBS:
        assert verb in out


def test_a_wrong_flag_is_one_clear_error(capsys):
    assert main(["sim", "--episodes", "0"]) == 2
    assert "--episodes must be >= 1" in capsys.readouterr().err


def test_demo_records_reads_back_and_writes_frames(tmp_path, capsys):
    assert main(["demo", "--episodes", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "success rate 100% (1/1)" in out and "corrections" in out
    assert (tmp_path / "run.mcap").stat().st_size > 0
    frames = sorted((tmp_path / "frames").glob("*.png"))
    assert len(frames) >= 5
    import cv2

    sheet = cv2.imread(str(tmp_path / "episode000-sheet.png"))
    assert sheet is not None and sheet.shape[1] == 4 * 320
