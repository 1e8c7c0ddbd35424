"""``cathlog view``: one recording's episodes as a rerun .rrd with a blueprint (and a viewer).

::

    cathlog view recordings/demo/run.mcap --episode 3            # -> run-episode00003.rrd
    cathlog view recordings/demo/run.mcap --out all.rrd --spawn   # every episode, open viewer

See :mod:`cathlog.analysis.rrd` for what the file holds.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from cathlog.analysis.rrd import export_episodes
from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.errors import ConfigError


@dataclass(frozen=True)
class ViewConfig:
    recording: str  # a .mcap file, or a split run's folder
    episode: int | None = None  # the episode to export (numbered from 0); none: every episode
    # the .rrd; "" = beside the recording: REC.rrd, or REC-episode00003.rrd with --episode 3
    out: str = ""
    spawn: bool = False  # open the rerun viewer on the file
    jpeg_quality: int = 90  # camera frames as JPEG of this quality; 0: raw pixels

    def __post_init__(self) -> None:
        if not Path(self.recording).exists():
            raise ConfigError(f"recording {self.recording} does not exist; pass REC.mcap")
        if self.episode is not None and self.episode < 0:
            raise ConfigError(f"--episode must be >= 0, got {self.episode}")
        if not 0 <= self.jpeg_quality <= 100:
            raise ConfigError(f"--jpeg-quality must be in 0..100 (0: raw), got {self.jpeg_quality}")
        if self.out and not self.out.endswith(".rrd"):
            raise ConfigError(f"--out must name a .rrd file, got {self.out!r}")

    @property
    def out_path(self) -> Path:
        if self.out:
            return Path(self.out)
        src = Path(self.recording)
        stem = src.name if src.is_dir() else src.stem
        suffix = "" if self.episode is None else f"-episode{self.episode:05d}"
        folder = src if src.is_dir() else src.parent
        return folder / f"{stem}{suffix}.rrd"


FLAGS = ConfigFlags(
    ViewConfig,
    [Flag("recording", "recording", metavar="REC.mcap"), "episode", "out", "spawn", "jpeg_quality"],
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    out = config.out_path
    episodes = None if config.episode is None else [config.episode]
    result = export_episodes(
        config.recording, out, episodes=episodes, jpeg_quality=config.jpeg_quality
    )
    out.with_name(out.name + ".json").write_text(json.dumps(asdict(config), indent=2) + "\n")
    print(
        f"wrote {result['episodes']} episode(s), {result['steps']} steps, {result['frames']} "
        f"frames -> {out}"
    )
    if config.spawn:
        viewer = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
        subprocess.Popen([viewer, str(out)])  # the viewer outlives this command
    return 0
