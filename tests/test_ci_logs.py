"""What a CI log sees of every long-running verb: plain progress lines, no carriage
returns, the last state at 100%, and the verb's own summary line after it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from cathlog.cli import main
from cathlog.progress import ENV_EVERY_S

LINE = re.compile(r"^(?P<desc>[a-z ]+): (?P<n>\d+)/(?P<total>\d+) (?P<unit>\w+) \(\d+%\) [\d.]+ s")


def progress_lines(err: str, desc: str) -> list[re.Match]:
    assert "\r" not in err and "\x1b" not in err  # no bar redraws, no terminal codes
    found = [m for m in map(LINE.match, err.splitlines()) if m and m["desc"] == desc]
    assert found, f"no {desc!r} progress line in:\n{err}"
    return found


def ends_complete(lines: list[re.Match], total: int) -> None:
    counts = [int(m["n"]) for m in lines]
    assert counts == sorted(counts) and counts[-1] == total == int(lines[-1]["total"])


@pytest.fixture(autouse=True)
def every_update(monkeypatch):
    monkeypatch.setenv(ENV_EVERY_S, "0")  # a line per update, as a slow job's log would show


def test_record(tmp_path, capsys):
    argv = ["record", "--episodes", "3", "--out", str(tmp_path), "--frames", "jpeg"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    lines = progress_lines(err, "record")
    ends_complete(lines, 3)
    assert [int(m["n"]) for m in lines] == [1, 2, 3] and "success=3/3" in err
    assert out.strip().splitlines()[-1].startswith("recorded 3 episodes, success rate")


def test_demo(tmp_path, capsys):
    assert main(["demo", "--episodes", "2", "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    ends_complete(progress_lines(err, "record"), 2)
    assert "success rate" in out and out.strip().splitlines()[-1].startswith("recording ")


def test_vision_train_and_eval(tmp_path, capsys):
    ckpt = tmp_path / "unet.pt"
    argv = ["vision", "train", "--out", str(ckpt), "--originals", "3", "--steps", "4"]
    assert main([*argv, "--crop-px", "32", "--base-channels", "4", "--depth", "2"]) == 0
    out, err = capsys.readouterr()
    lines = progress_lines(err, "vision train")
    ends_complete(lines, 4)
    assert "loss=" in lines[-1].string and out.strip().splitlines()[-1].startswith("trained in")
    assert main(["vision", "eval", "--frames", "3"]) == 0
    out, err = capsys.readouterr()
    ends_complete(progress_lines(err, "vision eval"), 3)
    assert "detection failures" in out.strip().splitlines()[-1]


def test_bench_sim(capsys):
    assert main(["bench", "sim", "--steps", "20", "--rounds", "2"]) == 0
    out, err = capsys.readouterr()
    ends_complete(progress_lines(err, "bench sim"), 2)
    assert "perception per frame" in out.strip().splitlines()[-1]


def test_a_real_pipe_gets_plain_lines_at_the_default_interval(tmp_path):
    # the default interval (5 s): a line every 5 s at most, and the final line, once
    env = {k: v for k, v in os.environ.items() if k != ENV_EVERY_S}
    done = subprocess.run(
        [sys.executable, "-m", "cathlog.cli", "record", "--episodes", "2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={**env, "PYTHONPATH": os.getcwd()},
    )
    assert done.returncode == 0, done.stderr
    lines = progress_lines(done.stderr, "record")
    ends_complete(lines, 2)
    assert len(lines) == len({m["n"] for m in lines})  # the final line is not repeated
    assert done.stdout.startswith("recorded 2 episodes")
