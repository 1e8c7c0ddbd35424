"""Read cathlog recordings back: tables as pandas DataFrames, frames as numpy arrays.

Every reader streams (``iter_decoded_messages(topics=...)``): memory holds the table being
built and at most a couple of frames, never the file. ``paths`` may be one ``.mcap`` file, a
folder of them (a split run), or a list of either.

Columns. Scalars keep their field names; repeated values are spread into one column per
element, named by the file's ``names`` metadata: ``observation.tip_x``, ``action.rotation``,
``policy_action.translation``, ``reward_progress`` (the env's ``info`` key), ``pose.tip_x_px``,
``membership_trans.NL``, ``rule_activation.NL_PS``. ``log_time_ns`` is the MCAP log time
(the run clock) and ``file`` the file a row came from.

Frames decode from every format the recorder writes (raw, JPEG, PNG, H.264 video; see
:mod:`cathlog.record.frames`); a video episode decodes from its first frame, an IDR frame,
whichever episode is asked for.

Integrity. A recording is untrusted input (:mod:`cathlog.untrusted`): only a regular file is
opened, every chunk's CRC is checked as it is read (``make_reader(validate_crcs=True)``), so a
damaged chunk is one :class:`~cathlog.errors.RecordingError` naming the file and the chunk's
byte range (``cathlog recover`` drops such chunks), and the config and names metadata are JSON
bounded in size and depth.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from mcap.decoder import DecoderFactory
from mcap.reader import McapReader, make_reader
from mcap.records import Schema
from mcap.stream_reader import CRCValidationError

from cathlog import fileio, untrusted
from cathlog.errors import RecordingError
from cathlog.record import schema as s
from cathlog.record.frames import FrameDecoder

_CLASS_BY_SCHEMA: dict[str, type] = {
    cls.DESCRIPTOR.full_name: cls for cls in (*s.TOPIC_TYPES.values(), *s.FRAME_TYPES.values())
}

PathsLike = str | os.PathLike[str] | Iterable[str | os.PathLike[str]]


class _Decoders(DecoderFactory):
    """Decodes cathlog's topics with cathlog's own classes (the version was checked on open)."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        cls = _CLASS_BY_SCHEMA.get(schema.name) if schema is not None else None
        if message_encoding != "protobuf" or cls is None:
            return None
        return cls.FromString


class RecordingInfo(NamedTuple):
    """What a recording says about itself: its metadata records and attachment names."""

    path: Path
    metadata: dict[str, dict[str, str]]  # record name -> key -> value
    names: dict[str, tuple[str, ...]]  # observation, action, reward_terms, fuzzy_sets
    config: dict[str, Any]
    attachments: tuple[str, ...]
    message_counts: dict[str, int]  # topic -> messages


class Frame(NamedTuple):
    """One camera frame and the step it belongs to (``step == length`` for the last state)."""

    episode: int
    step: int  # -1 when no step or summary shares its time
    sim_time_s: float
    log_time_ns: int
    image: np.ndarray  # uint8, (H, W) or (H, W, 3)


def _recover_hint(path: Path) -> str:
    return f"run `cathlog recover {path}` to rewrite its complete episodes into a new file"


class DamagedChunkError(RecordingError):
    """A chunk of a recording whose bytes are not what was written (CRC or decoding fails)."""


class CheckedReader:
    """An MCAP reader whose message iterators turn a damaged chunk into one
    :class:`DamagedChunkError` naming the file and the chunk's byte range (everything else
    is the wrapped ``McapReader``'s)."""

    def __init__(self, reader: McapReader, path: Path):
        self._reader = reader
        self.path = path

    def __getattr__(self, name: str) -> Any:
        return getattr(self._reader, name)

    def iter_decoded_messages(self, *args: Any, **kwargs: Any) -> Iterator[Any]:
        try:
            yield from self._reader.iter_decoded_messages(*args, **kwargs)
        except RecordingError:
            raise
        except Exception as err:  # mcap, zstd and protobuf raise many kinds for damaged bytes
            raise self._damaged(err) from None

    def iter_messages(self, *args: Any, **kwargs: Any) -> Iterator[Any]:
        try:
            yield from self._reader.iter_messages(*args, **kwargs)
        except Exception as err:  # as above
            raise self._damaged(err) from None

    def iter_metadata(self) -> Iterator[Any]:
        try:
            yield from self._reader.iter_metadata()
        except Exception as err:  # as above
            raise self._damaged(err, "its metadata") from None

    def iter_attachments(self) -> Iterator[Any]:
        try:
            yield from self._reader.iter_attachments()
        except Exception as err:  # as above
            raise self._damaged(err, "an attachment") from None

    def _damaged(self, err: Exception, where: str = "a chunk") -> DamagedChunkError:
        if isinstance(err, CRCValidationError):
            where = chunk_range(self._reader, err.record) or where
        return DamagedChunkError(
            f"recording {self.path}: {where} is damaged ({untrusted.printable(err, 160)}); its "
            f"messages cannot be trusted: {_recover_hint(self.path)} (it drops damaged chunks)"
        )


def chunk_range(reader: McapReader, chunk: Any) -> str:
    """ "bytes START-END" of ``chunk`` in the file, found by its index in the summary."""
    summary = reader.get_summary()
    for index in summary.chunk_indexes if summary is not None else ():
        if (index.message_start_time, index.message_end_time, index.uncompressed_size) == (
            getattr(chunk, "message_start_time", None),
            getattr(chunk, "message_end_time", None),
            getattr(chunk, "uncompressed_size", None),
        ):
            start = index.chunk_start_offset
            return f"the chunk at bytes {start}-{start + index.chunk_length}"
    return ""


@contextmanager
def open_recording(path: str | os.PathLike[str]) -> Iterator[McapReader]:
    """An MCAP reader of a checked cathlog recording: MCAP, with a summary, known schema;
    chunk CRCs are validated as chunks are read (module docstring)."""
    path = Path(path)
    untrusted.check_regular(path, error=RecordingError, what="recording")
    try:
        stream = open(path, "rb")  # closed by the with below
    except OSError as err:
        raise RecordingError(f"cannot open recording {path}: {err.strerror or err}") from err
    with stream:
        try:
            # reads clamped to the file: a damaged length cannot allocate gigabytes
            reader = make_reader(
                untrusted.ClampedReads(stream), validate_crcs=True, decoder_factories=[_Decoders()]
            )
        except Exception as err:
            raise RecordingError(
                f"{path} is not an MCAP file ({err}); expected a recording written by "
                "`cathlog record`"
            ) from err
        try:
            summary = reader.get_summary()
        except Exception as err:
            summary = None
            cause: Exception | None = err
        else:
            cause = None
        if summary is None:
            raise RecordingError(
                f"recording {path} has no valid summary: it was cut off (a crash, a full disk) "
                f"or is still being written; {_recover_hint(path)}"
            ) from cause
        checked = CheckedReader(reader, path)
        _check_version(path, _metadata(checked))  # type: ignore[arg-type]
        yield checked  # type: ignore[misc]


def _metadata(reader: McapReader) -> dict[str, dict[str, str]]:
    return {m.name: dict(m.metadata) for m in reader.iter_metadata()}


def _check_version(path: Path, metadata: dict[str, dict[str, str]]) -> None:
    recording = metadata.get(s.META_RECORDING)
    if recording is None:
        raise RecordingError(
            f"{path} is an MCAP file but not a cathlog recording (no {s.META_RECORDING!r} "
            "metadata record); expected a file written by `cathlog record`"
        )
    found = recording.get(s.KEY_SCHEMA_VERSION, "")
    if found != s.SCHEMA_VERSION:
        raise RecordingError(
            f"recording {path} has schema version {found!r}; this cathlog reads "
            f"{s.SCHEMA_VERSION!r}: read it with the cathlog version that wrote it "
            f"({metadata.get(s.META_VERSIONS, {}).get('cathlog', 'unknown')})"
        )


def recording_files(paths: PathsLike) -> list[Path]:
    """The ``.mcap`` files named by ``paths`` (folders expand to their sorted ``*.mcap``, where
    ``X.recovered.mcap`` stands for ``X.mcap``: :func:`cathlog.fileio.recording_files`)."""
    items = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
    files: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            found = fileio.recording_files(item)
            if not found:
                raise RecordingError(f"folder {item} holds no .mcap recording")
            files.extend(found)
        else:
            files.append(item)
    if not files:
        raise RecordingError("no recording given; pass a .mcap file or a folder of them")
    return files


def read_info(path: str | os.PathLike[str]) -> RecordingInfo:
    """The metadata, names, config and attachment names of one recording."""
    with open_recording(path) as reader:
        metadata = _metadata(reader)
        summary = reader.get_summary()
        assert summary is not None  # checked by open_recording
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        message_counts = {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
        attachments = tuple(a.name for a in summary.attachment_indexes)
    return RecordingInfo(
        path=Path(path),
        metadata=metadata,
        names=_names(metadata),
        config=_config(path, metadata),
        attachments=attachments,
        message_counts=message_counts,
    )


def _config(path: str | os.PathLike[str], metadata: dict[str, dict[str, str]]) -> dict[str, Any]:
    """The run's config (metadata ``config``), JSON bounded in size and depth."""
    raw = metadata.get(s.META_CONFIG, {}).get(s.KEY_CONFIG_JSON, "{}")
    config = untrusted.loads(raw, f"recording {path}: metadata config", error=RecordingError)
    if not isinstance(config, dict):
        raise RecordingError(f"recording {path}: its config metadata is not a JSON object")
    return config


def _names(metadata: dict[str, dict[str, str]]) -> dict[str, tuple[str, ...]]:
    stored = metadata.get(s.META_NAMES, {})
    out = {}
    for key, default in s.DEFAULT_NAMES.items():
        if key not in stored:
            out[key] = default
            continue
        names = untrusted.loads(stored[key], f"metadata names.{key}", error=RecordingError)
        if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            raise RecordingError(f"metadata names.{key} is not a list of strings")
        out[key] = tuple(names)
    return out


def read_attachment(path: str | os.PathLike[str], name: str) -> bytes:
    """The bytes of one attachment (the phantom file, ``expert/<name>.png``)."""
    with open_recording(path) as reader:
        for attachment in reader.iter_attachments():
            if attachment.name == name:
                return attachment.data
        names = [untrusted.printable(a.name, 80) for a in reader.iter_attachments()]
    raise RecordingError(
        f"recording {path} has no attachment {untrusted.printable(repr(name), 80)}; it has {names}"
    )


def read_episode_phantom(paths: PathsLike, episode: int) -> str:
    """The text of the phantom file episode ``episode`` ran in: a generated anatomy's attachment
    ``phantoms/<name>.json``, else the run's phantom attachment. Its SHA-256 is checked
    against the one the episode's summary recorded (when it recorded one)."""
    import hashlib

    for path in recording_files(paths):
        episodes = read_episodes(path)
        rows = episodes[episodes["episode"] == episode] if len(episodes) else episodes
        if not len(rows):
            continue
        row = rows.iloc[0]
        info = read_info(path)
        name = str(row.get("phantom", "") or "")
        wanted = f"{s.ATTACH_PHANTOM_PREFIX}{name}.json"
        if not name or wanted not in info.attachments:
            wanted = info.metadata.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_FILE, "")
        if not wanted or wanted not in info.attachments:
            raise RecordingError(
                f"recording {path}: episode {episode} ran in phantom {name or '?'!r}, whose "
                "file is not attached (a recording made before phantoms were attached)"
            )
        text = read_attachment(path, wanted).decode()
        sha = str(row.get("phantom_sha256", "") or "")
        if sha and hashlib.sha256(text.encode()).hexdigest() != sha:
            raise RecordingError(
                f"recording {path}: the attachment {wanted!r} is not the phantom episode "
                f"{episode} ran in (SHA-256 differs from its summary's {sha[:12]}...)"
            )
        return text
    raise RecordingError(f"no episode {episode} in {[str(p) for p in recording_files(paths)]}")


# --- tables ---------------------------------------------------------------------------------
def _element_names(field_name: str, names: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    obs, act, sets = names[s.KEY_OBS_NAMES], names[s.KEY_ACTION_NAMES], names[s.KEY_FUZZY_SETS]
    return {
        "observation": obs,
        "final_observation": obs,
        "action": act,
        "policy_action": act,
        "membership_trans": sets,
        "membership_rot": sets,
        "rule_activation": tuple(f"{a}_{b}" for a in sets for b in sets),
    }.get(field_name, ())


def flatten(record: Any, names: dict[str, tuple[str, ...]]) -> dict[str, Any]:
    """One table row of a record: repeated values spread into named columns."""
    row: dict[str, Any] = {}
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        if isinstance(value, s.Pose2):
            row[f"{f.name}.tip_x_px"], row[f"{f.name}.tip_y_px"] = value.tip_px
            row[f"{f.name}.heading_deg"] = value.heading_deg
            row[f"{f.name}.bend_offset_px"] = value.bend_offset_px
        elif f.name == "reward_terms":
            row.update({f"reward_{term}": v for term, v in value.items()})
        elif f.name in ("bifurcation_errors", "candidates"):
            row[f.name] = [dataclasses.asdict(e) for e in value]
        elif isinstance(value, tuple):
            labels = _element_names(f.name, names)
            if len(labels) != len(value):
                labels = tuple(str(i) for i in range(len(value)))
            row.update({f"{f.name}.{label}": v for label, v in zip(labels, value, strict=True)})
        else:
            row[f.name] = value
    return row


def _read_table(paths: PathsLike, topic: str) -> pd.DataFrame:
    record_type = s.RECORD_TYPES[topic]
    rows: list[dict[str, Any]] = []
    for path in recording_files(paths):
        with open_recording(path) as reader:
            names = _names(_metadata(reader))
            for _, _, message, decoded in reader.iter_decoded_messages(topics=[topic]):
                row = flatten(record_type.from_proto(decoded), names)
                row["log_time_ns"] = message.log_time
                row["file"] = path.name
                rows.append(row)
    columns = [f.name for f in dataclasses.fields(record_type)] if not rows else None
    return pd.DataFrame(rows, columns=columns)


def read_steps(paths: PathsLike) -> pd.DataFrame:
    """One row per env step (``/step``)."""
    return _read_table(paths, s.TOPIC_STEP)


def read_episodes(paths: PathsLike) -> pd.DataFrame:
    """One row per complete episode (``/episode/summary``)."""
    return _read_table(paths, s.TOPIC_SUMMARY)


def read_corrections(paths: PathsLike) -> pd.DataFrame:
    """One row per expert correction (``/expert/correction``)."""
    return _read_table(paths, s.TOPIC_CORRECTION)


def read_fuzzy(paths: PathsLike) -> pd.DataFrame:
    """One row per fuzzy-controller iteration (``/fuzzy/step``)."""
    return _read_table(paths, s.TOPIC_FUZZY)


def read_perception(paths: PathsLike) -> pd.DataFrame:
    """One row per processed frame (``/perception``); ``centerline_px`` is an (N, 2) array."""
    return _read_table(paths, s.TOPIC_PERCEPTION)


def read_logs(paths: PathsLike) -> pd.DataFrame:
    """One row per ``/log`` message: log_time_ns, level (name), message, name."""
    levels = {v: k for k, v in s.LOG_LEVELS.items()}
    rows = []
    for path in recording_files(paths):
        with open_recording(path) as reader:
            for _, _, message, log in reader.iter_decoded_messages(topics=[s.TOPIC_LOG]):
                rows.append(
                    {
                        "log_time_ns": message.log_time,
                        "level": levels.get(log.level, "unknown"),
                        "message": log.message,
                        "name": log.name,
                        "file": path.name,
                    }
                )
    return pd.DataFrame(rows, columns=["log_time_ns", "level", "message", "name", "file"])


# --- frames ---------------------------------------------------------------------------------
def _episode_range(reader: McapReader, path: Path, episode: int) -> tuple[int, int]:
    """[start, end] run-clock ns of one episode, from the summaries (frames are not decoded)."""
    start = 0
    for _, _, message, summary in reader.iter_decoded_messages(topics=[s.TOPIC_SUMMARY]):
        if summary.episode == episode:
            return start, message.log_time
        start = message.log_time + 1  # the next reset comes 1 ns later (see the writer)
    raise RecordingError(f"recording {path} has no complete episode {episode}")


def iter_frames(path: str | os.PathLike[str], episode: int | None = None) -> Iterator[Frame]:
    """The camera frames of one recording (of one episode), decoded one at a time.

    A frame belongs to the step (or the episode summary, for the last state) that shares its
    log time; it is held back only until the next message tells whether one does. Frames are
    decoded in file order as they come (a video frame needs the frames before it).
    """
    path = Path(path)
    decoder = FrameDecoder(path)
    with open_recording(path) as reader:
        bounds: dict[str, int] = {}
        episode_start = 0
        if episode is not None:
            episode_start, end = _episode_range(reader, path, episode)
            bounds = {"starting_at": episode_start, "ending_at": end}
        topics = [s.TOPIC_IMAGE, s.TOPIC_STEP, s.TOPIC_SUMMARY]
        pending: list[tuple[int, np.ndarray]] = []  # (log time, image) waiting for their step
        last = (-1, -1, -1, 0.0)  # log time, episode, step, sim time of the last step
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics, **bounds):
            t = message.log_time
            for frame_t, image in pending:
                if frame_t < t:  # no step came at its time
                    yield Frame(last[1], -1, (frame_t - episode_start) / 1e9, frame_t, image)
            pending = [(frame_t, image) for frame_t, image in pending if frame_t == t]
            if channel.topic == s.TOPIC_IMAGE:
                image = decoder.decode(decoded, t)
                if last[0] == t:
                    yield Frame(last[1], last[2], last[3], t, image)
                else:
                    pending.append((t, image))
                continue
            is_step = channel.topic == s.TOPIC_STEP
            index = decoded.step if is_step else decoded.length
            last = (t, decoded.episode, index, decoded.sim_time_s)
            for _, image in pending:
                yield Frame(last[1], last[2], last[3], t, image)
            pending = []
            if not is_step:
                episode_start = t + 1  # the next reset comes 1 ns later (see the writer)
        for frame_t, image in pending:
            yield Frame(last[1], -1, (frame_t - episode_start) / 1e9, frame_t, image)


def read_frame(path: str | os.PathLike[str], episode: int, step: int) -> np.ndarray:
    """The camera frame of one step: uint8, (H, W) or (H, W, 3)."""
    for frame in iter_frames(path, episode=episode):
        if frame.step == step:
            return frame.image
    raise RecordingError(
        f"recording {path} has no camera frame for episode {episode}, step {step} (frames "
        "are recorded every --frame-every steps)"
    )
