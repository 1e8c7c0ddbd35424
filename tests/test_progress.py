"""Progress in a CI log: plain lines, no carriage returns; a bar on a terminal."""

from __future__ import annotations

import io

from cathlog.progress import PlainProgress, progress


def test_not_a_terminal_prints_plain_lines_and_the_last_state():
    out = io.StringIO()
    bar = progress(range(10), desc="train sac", unit="ep", stream=out, every_s=0.0)
    assert isinstance(bar, PlainProgress)
    for i in bar:
        bar.set_postfix(success=f"{i}/10")
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines[0].startswith("train sac: 1/10 ep (10%)")
    assert lines[-1].startswith("train sac: 10/10 ep (100%)") and "success=9/10" in lines[-1]
    assert "left" in lines[0] and "left" not in lines[-1]


def test_plain_lines_are_throttled_but_the_final_line_stays():
    out = io.StringIO()
    with progress(total=1000, desc="convert", unit="frames", stream=out, every_s=3600) as bar:
        for _ in range(1000):
            bar.update(1)
    assert out.getvalue().splitlines() == [out.getvalue().splitlines()[-1]]
    assert out.getvalue().startswith("convert: 1000/1000 frames (100%)")
    bar.close()  # twice is fine, prints nothing more
    assert len(out.getvalue().splitlines()) == 1


def test_a_terminal_gets_a_tqdm_bar():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    bar = progress(range(3), desc="x", stream=Tty())
    assert type(bar).__name__ == "tqdm"
    assert list(bar) == [0, 1, 2]


def test_the_interval_comes_from_the_environment(monkeypatch):
    import pytest

    from cathlog.errors import ConfigError
    from cathlog.progress import ENV_EVERY_S, PLAIN_EVERY_S, plain_every_s

    monkeypatch.delenv(ENV_EVERY_S, raising=False)
    assert plain_every_s() == PLAIN_EVERY_S
    monkeypatch.setenv(ENV_EVERY_S, "0")
    out = io.StringIO()
    for _ in progress(range(3), desc="x", stream=out):
        pass
    assert [line.split(" ")[1] for line in out.getvalue().splitlines()] == ["1/3", "2/3", "3/3"]
    monkeypatch.setenv(ENV_EVERY_S, "soon")
    with pytest.raises(ConfigError, match=r"CATHLOG_PROGRESS_EVERY_S.*'soon'"):
        progress(range(3), stream=io.StringIO())
