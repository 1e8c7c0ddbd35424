"""The recorder: typed ``write_*`` methods over one MCAP file (or one file per N episodes).

::

    with Recorder("recordings/run/run.mcap", config=cfg, seed=0, phantom="renal.json",
                  frames=FrameConfig.TRAINING) as rec:
        rec.write_step(Step(...)); rec.write_frame(sim_time_s, image)
        rec.end_episode(EpisodeSummary(...))   # writes the summary, closes the chunk, flushes

Frames. ``frames`` (a :class:`~cathlog.record.frames.FrameConfig`) says how frames are
stored: raw, JPEG, PNG, H.264 video or not at all; the writer process encodes them.

Durability. ``end_episode`` closes the open chunk, flushes the file and, by default, returns
once the episode is in it (written to the operating system, not fsynced): a crash of either
process (this one or the writer) loses at most the episode in flight, and ``cathlog recover
FILE`` rewrites the complete ones. With ``fast=True`` it returns once the *previous* episode
is in the file and this one is handed over: the env does not wait for the last frames to be
encoded and written, a crash of this process still loses nothing handed over, but a writer
process that dies may take the previous episode with it. A new file is
created exclusively at its final path; an existing one is only replaced with
``overwrite=True``, and then through a temporary file beside it that replaces it when the
recording is closed, so an existing recording is never left half-written.

Where the work happens. By default a writer process builds, serialises, encodes and writes
every message (:mod:`cathlog.record.process`): a step pays for handing records and the frame
over, ~0.3 ms with a 960x720 frame. The process writes what it was handed even if this
process is killed, and ``close`` returns once everything is in the file. Errors it meets are
raised by the next call, as a :class:`RecordingError` naming the file.

Splitting. With ``episodes_per_file=N``, ``path`` is a folder and every N episodes go to the
next of ``run-00000.mcap``, ``run-00001.mcap``, ...; each file carries the same metadata and
attachments, so each reads on its own. Episode numbers and the run clock continue across
files.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from cathlog import constants as K
from cathlog import untrusted
from cathlog.errors import RecordingError
from cathlog.record import schema as s
from cathlog.record.frames import FrameConfig
from cathlog.record.process import WriterProcess
from cathlog.record.sink import COMPRESSION, Inline, check_destination

SPLIT_PATTERN = "run-{index:05d}.mcap"
DEFAULT_CHUNK_SIZE = 1 << 20  # bytes; a chunk closes sooner at every episode's end


def _package_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return ""


def git_commit() -> str:
    """The commit of the cathlog checkout, "" outside git (or when git is missing)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def _run_metadata(run: Mapping[str, Any] | None, seed: int | None) -> dict[str, str]:
    """The ``run`` record: every key of ``schema.META_RUN`` as a string ("" when unknown)."""
    run = dict(run or {})
    kind = str(run.get(s.KEY_RUN_KIND, "record"))
    if kind not in s.RUN_KINDS:
        raise RecordingError(f"run kind {kind!r} is not one of {s.RUN_KINDS}")
    keys = (
        s.KEY_RUN_ALGORITHM,
        s.KEY_RUN_POLICY,
        s.KEY_RUN_PHANTOM,
        s.KEY_RUN_TRAIN_PHANTOM,
        s.KEY_RUN_ID,
    )
    out = {s.KEY_RUN_KIND: kind, **{k: str(run.get(k, "")) for k in keys}}
    default_seed = "" if seed is None else str(int(seed))
    out[s.KEY_RUN_SEED] = str(run.get(s.KEY_RUN_SEED, default_seed))
    extra = {str(k): str(v) for k, v in run.items() if k not in out}
    return {**out, **extra}


def _names_metadata(names: Mapping[str, tuple[str, ...]] | None) -> dict[str, str]:
    merged = {**s.DEFAULT_NAMES, **(names or {})}
    return {key: json.dumps(list(values)) for key, values in merged.items()}


def _observation_names(config: Mapping[str, Any] | None) -> dict[str, tuple[str, ...]]:
    """The observation's field names of the env the config records (its ``env.observation``
    version, cathlog.constants.OBS_VERSIONS; "paper12" where it has none)."""
    env = (config or {}).get("env")
    version = env.get("observation", K.OBS_PAPER12) if isinstance(env, Mapping) else None
    return {s.KEY_OBS_NAMES: K.obs_names(version)} if version in K.OBS_VERSIONS else {}


class Recorder:
    """Records one run to MCAP. All times are simulation times; see :mod:`cathlog.record.schema`.

    Args:
        path: the ``.mcap`` file, or with ``episodes_per_file`` the folder of ``run-NNNNN.mcap``.
        config: the run's full config (JSON-serialisable), stored as JSON metadata.
        seed: the run's seed, stored as metadata.
        phantom: the phantom file; attached, and its ``name`` and ``format`` stored.
        names: names of repeated elements (``observation``, ``action``, ``reward_terms``,
            ``fuzzy_sets``) when they differ from ``cathlog.constants``.
        run: what the run is (``schema.META_RUN``: kind, algorithm, policy, phantom, seed,
            ...), stored as the ``run`` metadata record so the analysis can group runs.
        overwrite: replace an existing recording (``--overwrite``).
        episodes_per_file: start a new file every this many episodes (None: one file).
        chunk_size: bytes after which a chunk closes before the episode ends.
        compression: "zstd", "lz4" or "none" for the MCAP chunks, or "auto" (the default):
            "none" when raw frames are recorded, else "zstd". Sensor noise makes raw frames
            nearly incompressible: zstd saves ~33% of a 960x720 frame for ~3 ms of CPU,
            more than an env step; JPEG/PNG/H.264 data is small and already compressed.
        frames: how camera frames are stored (:class:`~cathlog.record.frames.FrameConfig`;
            default ``FrameConfig.RAW``; training runs pass ``FrameConfig.TRAINING``). Its
            ``every`` and ``key_frames`` tell :class:`~cathlog.record.wrapper.RecordEpisodes`
            which frames to hand over.
        fast: ``end_episode`` waits only for the previous episode (see Durability above).
        background: write in a process of its own (the default; see
            :mod:`cathlog.record.process`), so that a step pays only for handing its records
            over; errors surface at the next call. False: write in this thread, each call
            returning once its message is written (the same bytes, ~1 ms a frame slower).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        config: Mapping[str, Any] | None = None,
        seed: int | None = None,
        phantom: str | os.PathLike[str] | None = None,
        names: Mapping[str, tuple[str, ...]] | None = None,
        run: Mapping[str, Any] | None = None,
        overwrite: bool = False,
        episodes_per_file: int | None = None,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "auto",
        background: bool = True,
        frames: FrameConfig | None = None,
        fast: bool = False,
    ):
        if compression not in (*COMPRESSION, "auto"):
            raise RecordingError(
                f"compression {compression!r} is not one of {(*COMPRESSION, 'auto')} "
                "(--compression)"
            )
        self.frames = frames or FrameConfig.RAW
        if not isinstance(self.frames, FrameConfig):
            raise RecordingError(
                f"frames={self.frames!r} is not a cathlog.record.FrameConfig "
                "(e.g. FrameConfig.TRAINING or FrameConfig(format='jpeg'))"
            )
        if compression == "auto":
            raw = self.frames.format == "raw" and self.frames.recorded
            compression = "none" if raw else "zstd"
        self.fast = fast
        if episodes_per_file is not None and episodes_per_file < 1:
            raise RecordingError(
                f"episodes_per_file={episodes_per_file} must be at least 1 (or None for one file)"
            )
        self._root = Path(path)
        self._overwrite = overwrite
        self._episodes_per_file = episodes_per_file
        self._chunk_size = chunk_size
        self._compression = compression
        self._phantom = self._read_phantom(phantom)
        self._metadata = self._build_metadata(config, seed, names, run)
        self._clock_ns = 0  # run clock at the current episode's reset
        self._last_ns = 0
        self._episodes_in_file = 0
        self._file_index = 0
        self._file_open = False
        self._closed = False
        self.paths: list[Path] = []  # every file written (or being written), in order
        self._attached: set[tuple[int, str]] = set()  # (file index, attachment) written
        if episodes_per_file is not None:
            self._refuse_existing_split()
        # refused here, before a writer process starts; the process opens the file
        check_destination(self._file_path(), overwrite=overwrite)
        if background:  # without frames, the frame ring shrinks to a page
            self._sink = WriterProcess(0 if self.frames.format == "none" else None)
        else:
            self._sink = Inline()
        self._open_file()

    # --- setup -----------------------------------------------------------------------------
    def _read_phantom(self, phantom: str | os.PathLike[str] | None) -> tuple[str, bytes, dict]:
        if phantom is None:
            return ("", b"", {})

        path = Path(phantom)
        # bounded like any phantom (a 200 MB file would be copied into every recording)
        data = untrusted.read_bytes(
            path, limit="phantom_bytes", error=RecordingError, what="phantom file to attach"
        )
        try:
            doc = untrusted.loads(data, path, error=RecordingError, limit="phantom_bytes")
        except RecordingError:
            doc = {}
        return (path.name, data, doc if isinstance(doc, dict) else {})

    def _build_metadata(
        self,
        config: Mapping[str, Any] | None,
        seed: int | None,
        names: Any,
        run: Mapping[str, Any] | None = None,
    ) -> dict[str, dict[str, str]]:
        phantom_file, _, doc = self._phantom
        try:
            config_json = json.dumps(config or {}, sort_keys=True, default=str)
        except (TypeError, ValueError) as err:
            raise RecordingError(f"config cannot be stored as JSON: {err}") from err
        return {
            s.META_RECORDING: {
                s.KEY_SCHEMA_VERSION: s.SCHEMA_VERSION,
                s.KEY_SEED: "" if seed is None else str(int(seed)),
                s.KEY_PHANTOM_NAME: str(doc.get("name", "")),
                s.KEY_PHANTOM_FORMAT: str(doc.get("format", "")),
                s.KEY_PHANTOM_FILE: phantom_file,
                s.KEY_GIT_COMMIT: git_commit(),
                s.KEY_EPISODES_PER_FILE: str(self._episodes_per_file or ""),
            },
            s.META_VERSIONS: {d: _package_version(d) for d in s.VERSIONED_DISTRIBUTIONS},
            s.META_CONFIG: {s.KEY_CONFIG_JSON: config_json},
            s.META_NAMES: _names_metadata({**_observation_names(config), **(names or {})}),
            s.META_RUN: _run_metadata(run, seed),
            s.META_FRAMES: self.frames.metadata(),
        }

    def _refuse_existing_split(self) -> None:
        existing = sorted(self._root.glob("run-*.mcap")) if self._root.is_dir() else []
        if existing and not self._overwrite:
            raise RecordingError(
                f"folder {self._root} already holds recordings ({existing[0].name}, ...); pass "
                "--overwrite (overwrite=True) to replace them, or choose another --out"
            )

    def _file_path(self) -> Path:
        if self._episodes_per_file is None:
            return self._root
        return self._root / SPLIT_PATTERN.format(index=self._file_index)

    def _open_file(self) -> None:
        path = self._file_path()
        library = f"cathlog {_package_version('cathlog')}"
        submit = self._sink.submit
        submit(
            "open",
            str(path),
            self._overwrite,
            self._chunk_size,
            self._compression,
            library,
            self.frames,
        )
        self._file_open = True
        self.paths.append(path)
        recording = {**self._metadata[s.META_RECORDING], s.KEY_FILE_INDEX: str(self._file_index)}
        submit("metadata", s.META_RECORDING, recording)
        for name, data in self._metadata.items():
            if name != s.META_RECORDING:
                submit("metadata", name, data)
        phantom_file, data, _ = self._phantom
        if phantom_file:
            submit("attachment", phantom_file, s.MEDIA_JSON, data, self._clock_ns)

    @property
    def path(self) -> Path:
        """The file written now (the last one when split)."""
        return self.paths[-1]

    # --- writing ---------------------------------------------------------------------------
    def _ready(self) -> None:
        """Refuse writes after close; open the next file of a split run on its first write."""
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed; open a new Recorder")
        if not self._file_open:
            self._open_file()

    def log_time_ns(self, sim_time_s: float) -> int:
        """The run-clock time (ns) of an episode time (s since its reset)."""
        return self._clock_ns + round(float(sim_time_s) * 1e9)

    def _time(self, sim_time_s: float) -> int:
        """The log time of a message at ``sim_time_s``, after checking one may be written."""
        self._ready()
        t = self.log_time_ns(sim_time_s)
        self._last_ns = max(self._last_ns, t)
        return t

    def _write(self, record: Any) -> None:
        self._sink.submit("record", record, self._time(record.sim_time_s))

    def write_step(self, step: s.Step) -> None:
        self._write(step)

    def write_perception(self, perception: s.Perception) -> None:
        self._write(perception)

    def write_correction(self, correction: s.ExpertCorrection) -> None:
        self._write(correction)

    def write_fuzzy_step(self, fuzzy: s.FuzzyStep) -> None:
        self._write(fuzzy)

    def write_frame(self, sim_time_s: float, image: np.ndarray, *, key: bool = False) -> None:
        """The camera frame (uint8, (H, W) or (H, W, 3)) of the step at ``sim_time_s``,
        encoded by ``frames`` (dropped with format "none"); ``key``: a key frame, kept
        whole (a correction's or an episode's last)."""
        image = s.check_image(image)
        t = self._time(sim_time_s)
        if self.frames.format != "none":
            self._sink.frame(t, image, bool(key))

    def write_tip(self, sim_time_s: float, tip_px: tuple[float, float], heading_deg: float) -> None:
        """The tip pose (px, deg with y up) of the step at ``sim_time_s``."""
        tip = (float(tip_px[0]), float(tip_px[1]))
        self._sink.submit("tip", self._time(sim_time_s), tip, float(heading_deg))

    def write_skeleton(self, sim_time_s: float, points_px: np.ndarray) -> None:
        """The catheter skeleton ((N, 2) px) of the step at ``sim_time_s``."""
        points = np.asarray(points_px, dtype=np.float64)
        if points.ndim != 2 or points.shape[1:] != (2,):
            points = points.reshape(-1, 2)
        # not a new view of an (N, 2) array: the perception record's same centerline is then
        # pickled once for the writer process
        self._sink.submit("skeleton", self._time(sim_time_s), points)

    def write_log(self, sim_time_s: float, text: str, level: str = "info") -> None:
        if level not in s.LOG_LEVELS:
            raise RecordingError(f"log level {level!r} is not one of {tuple(s.LOG_LEVELS)}")
        self._sink.submit("log", self._time(sim_time_s), str(text), level)

    def add_attachment(self, name: str, data: bytes, media_type: str) -> None:
        """Attach a file to the current MCAP file (at the current run-clock time)."""
        self._ready()
        self._sink.submit("attachment", name, media_type, bytes(data), self._last_ns)

    def attach_phantom(self, name: str, text: str) -> str:
        """Attach a phantom file an episode runs in as ``phantoms/<name>.json``, once per MCAP
        file (a split run attaches it again in each file that has an episode in it); returns
        the attachment's name."""
        self._ready()
        attachment = f"{s.ATTACH_PHANTOM_PREFIX}{name}.json"
        key = (self._file_index, attachment)
        if key not in self._attached:
            self._attached.add(key)
            self.add_attachment(attachment, text.encode(), s.MEDIA_JSON)
        return attachment

    def attach_image(self, name: str, image: np.ndarray) -> None:
        """Attach an image (e.g. an expert pose image) as ``expert/<name>.png``, or as
        ``expert/<name>.jpg`` (at the key frames' quality) when ``frames`` is lossy; the
        writer process encodes it."""
        image = np.array(s.check_image(image))  # a copy: it is pickled later, in a batch
        self._ready()
        self._sink.submit("image_attachment", name, image, self._last_ns)

    @property
    def run_clock_ns(self) -> int:
        """The run clock (ns) at the current episode's reset."""
        return self._clock_ns

    def continue_clock(self, clock_ns: int) -> None:
        """Start the run clock at ``clock_ns`` (a resumed training run's next file continues
        the clock of the files before it); only before anything is written."""
        if self._last_ns:
            raise RecordingError(f"recording {self.path}: the run clock is already running")
        self._clock_ns = self._last_ns = int(clock_ns)

    def end_episode(self, summary: s.EpisodeSummary) -> None:
        """Write the summary, close the chunk and flush, then start the next episode's clock.

        Returns once the episode is in the file; with ``fast``, once it is handed over to the
        writer process (which writes it even if this process is then killed) and the
        previous episode is in the file."""
        self._write(summary)
        self._sink.submit("flush")
        if self.fast:
            self._sink.checkpoint()
        else:
            self._sink.wait()
        # the next episode's reset comes 1 ns after anything written so far
        self._clock_ns = self._last_ns + 1
        self._episodes_in_file += 1
        if (
            self._episodes_per_file is not None
            and self._episodes_in_file >= self._episodes_per_file
        ):
            self._sink.submit("finish")
            self._file_open = False
            self._file_index += 1
            self._episodes_in_file = 0

    def close(self) -> None:
        """Write the summary and footer; safe to call twice. With ``overwrite``, the
        recording replaces the old one now; stale ``run-NNNNN.mcap`` beyond the last are removed."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._file_open:
                self._sink.submit("finish")
                self._file_open = False
            self._sink.wait()
        finally:
            self._sink.stop()
        if self._episodes_per_file is not None and self._overwrite:
            written = set(self.paths)
            for stale in self._root.glob("run-*.mcap"):
                if stale not in written:
                    stale.unlink()

    def abort(self) -> None:
        """Stop without a summary, as a crash would (what was flushed stays recoverable)."""
        self._closed = True
        self._file_open = False
        self._sink.abort()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None:
            self.close()
            return
        try:  # finish what can be finished, but let the original error through
            self.close()
        except RecordingError:
            pass
