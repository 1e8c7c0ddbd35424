"""The verbs' flags, declared once from their configs (cathlog.commands._flags): the names the
README and the tests use, a default in every --help, one clear error for a bad value."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Literal

import pytest

from cathlog.cli import VERBS, build_parser, main
from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.errors import ConfigError

# every verb's flags as the README and the tests use them (sorted; positionals by name)
FLAGS = {
    "sim": "--episodes --json --observation --phantom --policy --seed",
    "demo": "--episodes --out --phantom --seed",
    "bench": "--phantom --rounds --steps name",
    "vision train": "--base-channels --batch-size --crop-px --depth --originals --out "
    "--overwrite --seed --steps",
    "vision eval": "--frames --no-roi --noise-scale --seed --segmenter",
    "record": "--bifurcation-error --compression --episodes --episodes-per-file --expert --fast "
    "--frame-every --frames --jpeg-quality --key-quality --no-key-frames --observation --out "
    "--overwrite --phantom --png-level --policy --quiet --seed --video-crf --video-preset",
    "recover": "--out/-o --overwrite file",
    "convert": "--fps --image-scale --images --out --overwrite --quiet --recover --repo-id "
    "--select sources",
    "report": "--aggregate --bootstrap --convergence-rule --convergence-threshold "
    "--convergence-window --error-episodes --error-source --flank --flank-edges --no-rrd --out "
    "--proposed --time-episodes inputs",
    "view": "--episode --jpeg-quality --out --spawn recording",
    "replay": "--episode --fuzzy-config --mode --out --overwrite --perception-config --phantom "
    "--segmenter --tolerance recording",
    "phantom list": "--json",
    "phantom show": "--out phantom",
    "phantom generate": "--check --check-episodes --count --family --jobs --max-seeds --no-sheet "
    "--out --overwrite --seed",
    "train": "--algo --bifurcation-error --checkpoint-every --device --episodes --expert "
    "--expert-data --frame-every --frames --obs-mode --observation --out --overwrite --phantom "
    "--quiet --resume --seed --set",
    "eval": "--checkpoint --episodes --frame-every --frames --out --overwrite --phantom --quiet "
    "--seed",
    "experiment": "--algos --backend --env-set --episodes --eval-episodes --eval-frames "
    "--eval-phantoms --eval-seed --expert --expert-episodes --expert-frame-every --expert-frames "
    "--expert-seed --first-seed --no-report --no-scale-schedule --no-views --out --overwrite "
    "--phantom --profile --quiet --ray-address --retries --seeds --set --view-episodes --workers",
}


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """verb (or "verb sub") -> its parser, each built as `cathlog VERB --help` builds it."""
    out = {}
    for verb in VERBS:
        top = build_parser([verb])
        (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
        parser = sub.choices[verb]
        nested = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if nested:
            out.update({f"{verb} {name}": p for name, p in nested[0].choices.items()})
        else:
            out[verb] = parser
    return out


PARSERS = _parsers()


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]


def test_every_verb_keeps_its_flag_names():
    found = {
        name: " ".join(
            sorted(
                "/".join(sorted(a.option_strings)) or a.dest
                for a in _options(p)
                if a.option_strings != ["--limit"]  # every verb's, checked below
            )
        )
        for name, p in PARSERS.items()
    }
    assert found == FLAGS


def test_every_verb_takes_limit():
    # --limit NAME=VALUE raises a limit on untrusted files (cathlog.untrusted) for one command
    for verb in VERBS:
        top = build_parser([verb])
        (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
        assert any(a.option_strings == ["--limit"] for a in sub.choices[verb]._actions), verb


@pytest.mark.parametrize("name", sorted(FLAGS))
def test_every_help_says_each_default(name):
    parser = PARSERS[name]
    for action in _options(parser):
        switch = action.nargs == 0
        if switch or action.required or not action.option_strings:
            continue
        assert action.help and "default:" in action.help, (name, action.option_strings)
        assert action.help.strip() != f"(default: {action.default})"
    text = parser.format_help()
    assert "(default:" in text or name in ("phantom list", "phantom show")


def test_record_help_says_episodes_count_from_zero_and_the_frames_default():
    text = PARSERS["record"].format_help()
    assert "from 0" in text
    assert "(default: training)" in " ".join(text.split())


def test_record_quiet_shows_no_progress_and_still_prints_its_line(tmp_path, capsys):
    out = tmp_path / "rec"
    argv = ["record", "--policy", "heuristic", "--episodes", "1", "--frames", "none"]
    assert main([*argv, "--frame-every", "0", "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "recorded 1 episodes" in captured.out
    assert "record:" not in captured.err and "ep/s" not in captured.err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["record", "--episodes", "x"], "argument --episodes: invalid int value: 'x'"),
        (["record", "--frames", "gif"], "argument --frames: invalid choice: 'gif'"),
        (["report", "--aggregate", "median", "r"], "argument --aggregate: invalid choice"),
        (["convert", "rec.mcap"], "the following arguments are required: --out"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_flag_and_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_value_the_config_refuses_is_the_config_error_naming_the_flag(capsys):
    assert main(["record", "--episodes", "0"]) == 2
    assert "--episodes must be >= 1, got 0" in capsys.readouterr().err


# --- the helper on a config of its own -----------------------------------------------------------


@dataclass(frozen=True)
class _Inner:
    phantom: str = "renal"  # the phantom to run
    width: int = 3


@dataclass(frozen=True)
class _Config:
    source: str  # what to read
    episodes: int = 10  # how many episodes
    # how frames are stored, the block comment above the field
    frames: Literal["raw", "jpeg"] = "raw"
    ids: tuple[int, ...] = ()  # some numbers
    limit: float | None = None  # an optional bound
    overwrite: bool = False  # replace what is there
    key_frames: bool = True  # keep the key frames
    progress: bool = True
    named: str = field(default="a", metadata={"help": "from the metadata", "choices": ("a", "b")})
    inner: _Inner = field(default_factory=_Inner)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")


def _toy() -> tuple[ConfigFlags, argparse.ArgumentParser]:
    flags = ConfigFlags(
        _Config,
        [
            Flag("source", "source"),
            "episodes",
            "frames",
            Flag("ids", "--id"),
            "limit",
            "overwrite",
            "key_frames",
            Flag("progress", "--quiet", help="no progress"),
            "named",
            "inner.phantom",
            Flag("inner.width", "--inner-width"),
        ],
    )
    parser = argparse.ArgumentParser()
    flags.add_to(parser)
    return flags, parser


def test_the_helper_turns_fields_into_flags_and_back():
    flags, parser = _toy()
    default = flags.build(parser.parse_args(["in.mcap"]))
    assert default == _Config(source="in.mcap")
    args = ["in.mcap", "--episodes", "3", "--frames", "jpeg", "--id", "1", "2", "--limit", "0.5"]
    args += ["--overwrite", "--no-key-frames", "--quiet", "--named", "b", "--phantom", "arch"]
    args += ["--inner-width", "7"]
    config = flags.build(parser.parse_args(args))
    assert config == _Config(
        source="in.mcap",
        episodes=3,
        frames="jpeg",
        ids=(1, 2),
        limit=0.5,
        overwrite=True,
        key_frames=False,
        progress=False,
        named="b",
        inner=_Inner(phantom="arch", width=7),
    )
    with pytest.raises(ConfigError, match="--episodes must be >= 1"):
        flags.build(parser.parse_args(["in.mcap", "--episodes", "0"]))


def test_the_helper_takes_help_from_comments_metadata_or_the_flag():
    _, parser = _toy()
    helps = {a.option_strings[0] if a.option_strings else a.dest: a.help for a in parser._actions}
    assert helps["--episodes"] == "how many episodes (default: 10)"
    assert helps["--frames"] == "how frames are stored, the block comment above the field " + (
        "(default: raw)"
    )
    assert helps["--limit"] == "an optional bound (default: none)"
    assert helps["--named"] == "from the metadata (default: a)"
    assert helps["--phantom"] == "the phantom to run (default: renal)"
    assert helps["--quiet"] == "no progress"
    assert helps["--no-key-frames"].startswith("keep the key frames (on by default")
    assert helps["source"] == "what to read"


def test_unset_flags_give_only_what_was_typed():
    flags = ConfigFlags(_Config, ["episodes", "overwrite", "key_frames"], unset=True)
    parser = argparse.ArgumentParser()
    flags.add_to(parser)
    assert flags.values(parser.parse_args([])) == {}
    assert flags.values(parser.parse_args(["--no-key-frames", "--episodes", "4"])) == {
        "episodes": 4,
        "key_frames": False,
    }
