"""What a replay needs from a recording: its checked metadata, episodes, phantom and configs.

Everything here only reads the source (opened read-only, never written). Bad input gets one
:class:`~cathlog.errors.ReplayError` (a :class:`~cathlog.errors.RecordingError`) naming the
file and the fix: a folder instead of a file, a missing episode, a phantom attachment that no
longer parses, a config this cathlog does not know. The reader itself refuses files that are
not MCAP, cut off, or of an unknown schema version.
"""

from __future__ import annotations

import dataclasses
import json
import os
import typing
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cathlog import untrusted
from cathlog.errors import ConfigError, PhantomError, ReplayError
from cathlog.fileio import sha256_file
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.sim.catalog import load_phantom
from cathlog.sim.env import EnvConfig
from cathlog.sim.families import is_family
from cathlog.sim.phantom import builtin_names, parse_phantom


@dataclass(frozen=True)
class Source:
    """A recording to replay: its path, what it says about itself, its hash and episodes."""

    path: Path
    info: reader.RecordingInfo
    sha256: str  # hex SHA-256 of the file's bytes
    summaries: dict[int, tuple[int, s.EpisodeSummary]]  # episode -> (log time ns, summary)

    @property
    def config(self) -> dict[str, Any]:
        return self.info.config

    @property
    def cathlog_version(self) -> str:
        return self.info.metadata.get(s.META_VERSIONS, {}).get("cathlog", "") or "unknown"

    def episode_range(self, episode: int) -> tuple[int, int]:
        """[start, end] run-clock ns of a complete episode (the summary's log time ends it)."""
        ordered = sorted(self.summaries.values(), key=lambda item: item[0])
        start = 0
        for log_time, summary in ordered:
            if summary.episode == episode:
                return start, log_time
            start = log_time + 1  # the next reset comes 1 ns later (see the writer)
        raise AssertionError(f"episode {episode} was checked by select_episodes")


def open_source(path: str | os.PathLike[str]) -> Source:
    """Check and describe one recording (a ``.mcap`` file written by cathlog)."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*.mcap"))
        hint = f" (it holds {', '.join(p.name for p in found[:3])}...)" if found else ""
        raise ReplayError(
            f"{path} is a folder{hint}; `cathlog replay` takes one .mcap file: replay each "
            "file of a split run on its own (each carries the run's config and phantom)"
        )
    info = reader.read_info(path)  # not MCAP, cut off, unknown schema version: one error each
    summaries: dict[int, tuple[int, s.EpisodeSummary]] = {}
    with reader.open_recording(path) as mcap:
        for _, _, message, decoded in mcap.iter_decoded_messages(topics=[s.TOPIC_SUMMARY]):
            summary = s.EpisodeSummary.from_proto(decoded)
            summaries[summary.episode] = (message.log_time, summary)
    return Source(path=path, info=info, sha256=sha256_file(path), summaries=summaries)


def select_episodes(source: Source, requested: Iterable[int] = ()) -> list[int]:
    """The episodes to replay: ``requested`` (all complete ones when empty), checked."""
    have = sorted(source.summaries)
    if not have:
        raise ReplayError(
            f"recording {source.path} holds no complete episode (no {s.TOPIC_SUMMARY}); "
            f"if it was cut off, run `cathlog recover {source.path}` first"
        )
    wanted = list(dict.fromkeys(int(e) for e in requested)) or have
    missing = [e for e in wanted if e not in source.summaries]
    if missing:
        raise ReplayError(
            f"recording {source.path} has no complete episode {', '.join(map(str, missing))}; "
            f"it holds episodes {_ranges(have)}: pass --episode with one of those"
        )
    return wanted


def _ranges(values: list[int]) -> str:
    """[0, 1, 2, 5] -> "0-2, 5"."""
    parts: list[str] = []
    start = prev = values[0]
    for v in [*values[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(parts)


# --- the phantom ----------------------------------------------------------------------------
def source_phantom(source: Source, override: str | None = None):
    """The phantom the recording ran in: its attachment (what it ran in, even if a built-in
    phantom changed since), else the config's built-in name; ``override`` (``--phantom``)
    replaces both. None for an anatomy family (``family:renal``): the env regenerates each
    episode's anatomy from its seed. A phantom *path* in the recording's config is never
    opened (the recording is untrusted: it could name ``/dev/zero`` or another user's file)."""
    if override:
        return load_phantom(override)
    name = source.info.metadata.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_FILE, "")
    if name and name in source.info.attachments:
        data = reader.read_attachment(source.path, name)
        origin = f"{source.path}#{name}"
        try:
            untrusted.check_size(data, origin, limit="phantom_bytes", error=PhantomError)
            return parse_phantom(data.decode("utf-8", errors="replace"), origin)
        except PhantomError as err:
            raise ReplayError(
                f"the phantom attachment {name!r} of recording {source.path} no longer parses "
                f"({err}); it was written by cathlog {source.cathlog_version}: replay with "
                "that version, or pass --phantom PATH with a phantom file this cathlog reads"
            ) from err
    configured = str(source.config.get("env", {}).get("phantom", ""))
    if configured.startswith("family:") and "pool=1" not in configured:
        return None  # an anatomy family: the env draws each episode's anatomy from its seed
    if not configured:
        raise ReplayError(
            f"recording {source.path} has no phantom attachment and its config names none; "
            "pass --phantom NAME|PATH with the phantom it was recorded in"
        )
    if not (is_family(configured) or configured.removeprefix("builtin:") in builtin_names()):
        raise ReplayError(
            f"recording {source.path} has no phantom attachment and its config names the "
            f"phantom file {untrusted.printable(repr(configured), 120)}; cathlog does not open "
            "paths named inside a recording: pass --phantom PATH with that file if you trust it"
        )
    try:
        return load_phantom(configured.removeprefix("builtin:"))
    except PhantomError as err:
        raise ReplayError(
            f"recording {source.path} has no phantom attachment and its config's phantom "
            f"{configured!r} cannot be loaded ({err}); pass --phantom NAME|PATH"
        ) from err


# --- configs --------------------------------------------------------------------------------
NEWER_WRITER = "the recording was made by another cathlog version: replay with that version"


def from_dict[T](cls: type[T], data: Any, where: str, fix: str = NEWER_WRITER) -> T:
    """A (nested) config dataclass from the JSON dict a recording stores; keys it lacks keep
    their defaults, keys this cathlog does not know are refused (``fix`` says what to do)."""
    if not isinstance(data, dict):
        raise ReplayError(f"config section {where!r} is {type(data).__name__}, expected an object")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ReplayError(
            f"config section {where!r} has keys this cathlog does not know: {unknown} "
            f"({cls.__name__} has {', '.join(known)}); {fix}"
        )
    values = {}
    for key, value in data.items():
        kind = hints[key]
        if dataclasses.is_dataclass(kind) and isinstance(value, dict):
            values[key] = from_dict(kind, value, f"{where}.{key}", fix)
        else:
            values[key] = tuples(value)
    try:
        return cls(**values)
    except (ConfigError, TypeError, ValueError) as err:
        raise ReplayError(f"config section {where!r} of the recording is refused: {err}") from err


def tuples(value: Any) -> Any:
    """JSON lists back to the tuples the frozen configs hold."""
    if isinstance(value, list):
        return tuple(tuples(v) for v in value)
    return value


def config_section[T](source: Source, name: str, cls: type[T]) -> T:
    """Section ``name`` of the recording's config as ``cls`` (defaults when it is absent)."""
    data = source.config.get(name)
    return cls() if data is None else from_dict(cls, data, name)


def env_config(source: Source, phantom):
    """The recording's EnvConfig (``config["env"]``), set to run in ``phantom``."""
    if "env" not in source.config:
        raise ReplayError(
            f"recording {source.path} stores no env config (config key 'env'); it was not "
            "written by `cathlog record` or the trainer, so its episodes cannot be rebuilt"
        )
    config = from_dict(EnvConfig, source.config["env"], "env")
    return config if phantom is None else dataclasses.replace(config, phantom=phantom.path)


def frame_every(source: Source) -> int:
    """How often the recorder rendered and stored a frame (its ``--frame-every``)."""
    record = source.config.get("record", {})
    if "frame_every" in record:
        return int(record["frame_every"])
    return 1 if source.info.message_counts.get(s.TOPIC_IMAGE, 0) else 0


def frame_schema(source: Source) -> str:
    """The schema of the recording's ``/camera/image`` channel ("" when it has none), e.g.
    ``foxglove.RawImage`` (lossless) or ``foxglove.CompressedImage``."""
    with reader.open_recording(source.path) as mcap:
        summary = mcap.get_summary()
        assert summary is not None  # checked by open_recording
        for channel in summary.channels.values():
            if channel.topic == s.TOPIC_IMAGE and channel.schema_id in summary.schemas:
                return summary.schemas[channel.schema_id].name
    return ""


# --- records by episode ---------------------------------------------------------------------
@dataclass
class EpisodeRecords:
    """One episode's records as written (each list in log-time order)."""

    steps: list[s.Step] = dataclasses.field(default_factory=list)
    perception: list[s.Perception] = dataclasses.field(default_factory=list)
    corrections: dict[int, s.ExpertCorrection] = dataclasses.field(default_factory=dict)
    fuzzy: dict[int, list[s.FuzzyStep]] = dataclasses.field(default_factory=lambda: {})
    tips: list[Any] = dataclasses.field(default_factory=list)  # foxglove.PoseInFrame per state
    summary: s.EpisodeSummary | None = None


def read_episodes(source: Source, episodes: Iterable[int]) -> dict[int, EpisodeRecords]:
    """The step, perception, correction, fuzzy, tip and summary records of ``episodes``."""
    wanted = set(episodes)
    out: dict[int, EpisodeRecords] = defaultdict(EpisodeRecords)
    bounds = sorted((source.episode_range(e), e) for e in wanted)
    topics = [
        s.TOPIC_STEP,
        s.TOPIC_PERCEPTION,
        s.TOPIC_CORRECTION,
        s.TOPIC_FUZZY,
        s.TOPIC_TIP,
        s.TOPIC_SUMMARY,
    ]
    with reader.open_recording(source.path) as mcap:
        for (start, end), episode in bounds:
            records = out[episode]
            messages = mcap.iter_decoded_messages(topics=topics, starting_at=start, ending_at=end)
            for _, channel, _, decoded in messages:
                topic = channel.topic
                if topic == s.TOPIC_TIP:
                    records.tips.append(decoded)
                    continue
                record = s.RECORD_TYPES[topic].from_proto(decoded)
                if topic == s.TOPIC_STEP:
                    records.steps.append(record)
                elif topic == s.TOPIC_PERCEPTION:
                    records.perception.append(record)
                elif topic == s.TOPIC_CORRECTION:
                    records.corrections[record.step] = record
                elif topic == s.TOPIC_FUZZY:
                    records.fuzzy.setdefault(record.step, []).append(record)
                else:
                    records.summary = record
    for records in out.values():
        for steps in records.fuzzy.values():
            steps.sort(key=lambda f: f.iteration)
    return dict(out)


def source_config_json(source: Source) -> str:
    """The recording's own config, as JSON (kept in the replay's config)."""
    return json.dumps(source.config, sort_keys=True, default=str)
