"""``RecordEpisodes``: a Gymnasium wrapper that records every step of an env to a Recorder.

Per step it writes a ``/step`` (the observation ``s_t`` the action was chosen on, the action
executed, the policy's action, the reward and its ``info["reward_<term>"]`` terms, the end
flags, the source and ``is_intervention``); per state (after reset and after every step)
the camera frame every ``frame_every``-th state, the tip pose, and the perception result when
the env puts one in ``info``; at the episode's end the ``/episode/summary``, after which the
recorder flushes. The summary's ``bifurcation_errors`` hold each expert correction's final
error and each crossing measured by :class:`~cathlog.control.crossing.MeasureCrossings`
(``info["bifurcation_crossings"]``), told apart by their ``kind``. Wrap it *outside* an
expert-correction wrapper (and outside MeasureCrossings), so that the action it is given is
the policy's and ``info`` says what was executed.

Key frames (the recorder's ``frames.key_frames``, on by default): the frame of the state a
correction starts from and the frame of an episode's last state are recorded whatever
``frame_every`` says, as key frames (kept whole: see :mod:`cathlog.record.frames`). Whether
a correction starts from a state is known only when the next step returns, so a state's
frame is handed over then (a reference is held meanwhile). With ``frame_every`` > 1 this
asks the env for every state's frame: free with perception in the loop (the env renders
each state once and perceives it), a render per state with privileged observations.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.record import schema as s
from cathlog.record.corrections import bifurcation_error, correction_records, crossing_errors
from cathlog.record.frames import FrameConfig
from cathlog.record.writer import Recorder

INFO_EXECUTED_ACTION = K.INFO_EXECUTED_ACTION
# Records (schema dataclasses: ExpertCorrection, FuzzyStep) a wrapper below emitted this step.
INFO_RECORDS = "records"

_HEADING = (K.OBS_NAMES.index("heading_cos"), K.OBS_NAMES.index("heading_sin"))
# The perceived centerline is smoothed to sub-pixel at ~1 px spacing; every 5th point (and
# the tip) draws the same curve and costs a fifth of the time to record.
CENTERLINE_STRIDE = 5


class RecordedInfo(dict):
    """A record in ``info`` that has been written and is read-only from then on: a deep copy
    of the info shares it. SB3's ``DummyVecEnv`` deep-copies every step's infos; an expert
    correction's record (its fuzzy steps, memberships, poses: ~10^4-10^5 Python objects) cost
    more to copy than the step's physics."""

    def __deepcopy__(self, memo: dict[int, Any]) -> RecordedInfo:
        return self


def _floats(values: Any) -> tuple[float, ...]:
    # Python floats, not numpy scalars: a tenth of the cost to hand to the writer process
    return tuple(np.asarray(values, np.float64).ravel().tolist())


def decimate(points_px: np.ndarray, stride: int = CENTERLINE_STRIDE) -> np.ndarray:
    """(N, 2) -> every ``stride``-th point, the last (the tip) always kept."""
    if len(points_px) <= 2:
        return points_px
    keep = points_px[::stride]
    return keep if len(points_px) % stride == 1 else np.vstack([keep, points_px[-1:]])


def pose_from_info(pose: Any) -> s.Pose2 | None:
    """A Pose2 from the env's pose dict (``Pose2D.as_dict()``: tip_px, heading, bend offset)."""
    if pose is None:
        return None
    if hasattr(pose, "as_dict"):
        pose = pose.as_dict()
    hx, hy = pose["heading"]
    return s.Pose2(
        tip_px=(float(pose["tip_px"][0]), float(pose["tip_px"][1])),
        heading_deg=math.degrees(math.atan2(hy, hx)),
        bend_offset_px=float(pose.get("bend_offset_px", 0.0)),
    )


class RecordEpisodes(gym.Wrapper):
    """Record every step, frame (every ``frame_every``-th state, and the key frames; 0: none)
    and episode. ``frame_every`` defaults to the recorder's ``frames.every``."""

    def __init__(self, env: gym.Env, recorder: Recorder, frame_every: int | None = None):
        super().__init__(env)
        frames = getattr(recorder, "frames", None)
        if not isinstance(frames, FrameConfig):
            # a stand-in for the Recorder (replay's capture): frames as frame_every says, no
            # key frames, as before they existed
            frames = FrameConfig(key_frames=False)
        frame_every = frames.every if frame_every is None else frame_every
        if frame_every < 0:
            raise ValueError(f"frame_every must be >= 0 (0: no frames), got {frame_every}")
        self.recorder = recorder
        self.frame_every = frame_every if frames.format != "none" else 0
        self.key_frames = frames.key_frames and self.frame_every > 0
        # the last state's frame, handed over at the next step: (sim time s, image, due)
        self._held: tuple[float, np.ndarray, bool] | None = None
        self.episode = -1  # index of the episode in flight (or last finished)
        self._obs: np.ndarray | None = None
        self._info: dict[str, Any] = {}
        self._seed: int | None = None
        self._step = 0
        self._return = 0.0
        self._interventions = 0
        self._corrections = 0
        self._bifurcation_errors: list[s.BifurcationError] = []
        self._in_episode = False
        self._phantom: dict[str, Any] = {}

    # --- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._release_frame(key=False)  # an episode left unfinished: its last frame
        self.episode += 1
        self._seed, self._obs, self._info = seed, obs, info
        self._step, self._return, self._interventions, self._corrections = 0, 0.0, 0, 0
        self._bifurcation_errors: list[s.BifurcationError] = []
        self._in_episode = True
        self._phantom = dict(info.get(K.INFO_PHANTOM) or {})
        attach = getattr(self.recorder, "attach_phantom", None)  # (a replay's capture has none)
        if self._phantom.get("family") and attach is not None:
            # a generated anatomy: its file goes into the recording with the episode
            attach(self._phantom["name"], self.env.unwrapped.phantom.source)
        self._record_state(obs, info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        # the frame of s_t, a key frame when an expert correction started from it
        self._release_frame(key=self.key_frames and K.INFO_CORRECTION in info)
        policy_action = np.asarray(info.get(K.INFO_POLICY_ACTION, action), np.float64)
        executed = np.asarray(info.get(INFO_EXECUTED_ACTION, action), np.float64)
        is_intervention = bool(info.get(K.INFO_IS_INTERVENTION, False))
        self._write_step(executed, policy_action, float(reward), terminated, truncated, info)
        if K.INFO_CORRECTION in info:  # written: from here on a read-only record
            info[K.INFO_CORRECTION] = RecordedInfo(info[K.INFO_CORRECTION])
        self._interventions += is_intervention
        self._return += float(reward)
        self._step += 1
        self._obs, self._info = obs, info
        self._record_state(obs, info, last=bool(terminated or truncated))
        if terminated or truncated:
            self._end_episode(obs, info)
        return obs, reward, terminated, truncated, info

    # --- what is written -------------------------------------------------------------------
    def _write_step(
        self,
        executed: np.ndarray,
        policy_action: np.ndarray,
        reward: float,
        terminated: bool,
        truncated: bool,
        info: dict[str, Any],
    ) -> None:
        prev = self._info
        is_intervention = bool(info.get(K.INFO_IS_INTERVENTION, False))
        records = list(info.get(INFO_RECORDS, ()))
        if K.INFO_CORRECTION in info:  # an expert correction ran inside this step
            raw = info[K.INFO_CORRECTION]
            correction, fuzzy = correction_records(
                raw,
                episode=self.episode,
                step=self._step,
                sim_time_s=float(prev.get(K.INFO_SIM_TIME_S, 0.0)),
                policy_action=policy_action,
            )
            records += [correction, *fuzzy]
            self._bifurcation_errors.append(
                bifurcation_error(raw, step=self._step, sim_time_s=correction.sim_time_s)
            )
            image = info.get(K.INFO_EXPERT_IMAGE)
            if image is not None:
                name = f"episode{self.episode:05d}-step{self._step:02d}-{correction.bifurcation}"
                self.recorder.attach_image(name.replace("@", "-at-"), np.asarray(image))
        crossings = info.get(K.INFO_CROSSINGS)
        if crossings:  # measured by cathlog.control.crossing.MeasureCrossings
            t = float(prev.get(K.INFO_SIM_TIME_S, 0.0))
            self._bifurcation_errors += crossing_errors(crossings, step=self._step, sim_time_s=t)
        for record in records:
            if isinstance(record, s.ExpertCorrection):
                self._corrections += 1
                self.recorder.write_correction(record)
            elif isinstance(record, s.FuzzyStep):
                self.recorder.write_fuzzy_step(record)
        self.recorder.write_step(
            s.Step(
                episode=self.episode,
                step=self._step,
                sim_time_s=float(prev.get(K.INFO_SIM_TIME_S, 0.0)),
                observation=_floats(self._obs),
                action=_floats(executed),
                policy_action=_floats(policy_action),
                reward=reward,
                reward_terms={t: float(info.get(f"reward_{t}", 0.0)) for t in K.REWARD_TERMS},
                terminated=bool(terminated),
                truncated=bool(truncated),
                source=str(info.get(K.INFO_SOURCE, K.SOURCE_POLICY)),
                is_intervention=is_intervention,
                is_success=bool(info.get(K.INFO_IS_SUCCESS, False)),
                failure=str(info.get(K.INFO_FAILURE, "")),
                at_bifurcation=bool(prev.get(K.INFO_AT_BIFURCATION, False)),
                vessel=str(prev.get(K.INFO_VESSEL, "")),
                target_distance_mm=float(prev.get(K.INFO_TARGET_DISTANCE_MM, 0.0)),
                contact_force=float(prev.get(K.INFO_CONTACT_FORCE, 0.0)),
            )
        )

    def _record_state(self, obs: np.ndarray, info: dict[str, Any], last: bool = False) -> None:
        """The frame, tip and perception of the state ``s_t`` just observed (``last``: the
        episode's last state)."""
        t = float(info.get(K.INFO_SIM_TIME_S, 0.0))
        due = bool(self.frame_every) and self._step % self.frame_every == 0
        if last and self.key_frames:
            self.recorder.write_frame(t, self._camera_image(), key=True)
        elif last and due:
            self.recorder.write_frame(t, self._camera_image())
        elif due or self.key_frames:  # any state may be where a correction starts
            self._held = (t, self._camera_image(), due)
        if K.INFO_TIP_PX in info:
            heading = math.degrees(math.atan2(obs[_HEADING[1]], obs[_HEADING[0]]))
            self.recorder.write_tip(t, tuple(info[K.INFO_TIP_PX]), heading)
        perceived = pose_from_info(info.get(K.INFO_PERCEIVED_POSE))
        if perceived is not None:
            truth = pose_from_info(info.get(K.INFO_TRUE_POSE))
            seen = info.get(K.INFO_PERCEPTION, {})
            centerline = decimate(np.asarray(seen.get("centerline_px", np.zeros((0, 2))), float))
            if len(centerline):
                self.recorder.write_skeleton(t, centerline)
            self.recorder.write_perception(
                s.Perception(
                    episode=self.episode,
                    step=self._step,
                    sim_time_s=t,
                    ok=bool(seen.get("ok", True)),
                    failure=str(seen.get("failure", "")),
                    centerline_px=centerline,
                    perceived=perceived,
                    truth=truth or s.Pose2(),
                    skeleton_px=len(centerline),
                    consecutive_failures=int(seen.get("consecutive_failures", 0)),
                    total_failures=int(seen.get("failures", 0)),
                    has_truth=truth is not None,
                )
            )

    def _release_frame(self, key: bool) -> None:
        """Hand the held frame of the last state over: when due, or as a key frame."""
        if self._held is not None:
            t, image, due = self._held
            self._held = None
            if key:
                self.recorder.write_frame(t, image, key=True)
            elif due:
                self.recorder.write_frame(t, image)

    def _camera_image(self) -> np.ndarray:
        """The grayscale frame when the env has one (half the bytes of render()'s RGB)."""
        base = self.env.unwrapped
        if hasattr(base, "frame"):
            return base.frame().image
        return np.asarray(self.env.render())

    def _end_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.recorder.end_episode(
            s.EpisodeSummary(
                episode=self.episode,
                length=self._step,
                episode_return=self._return,
                success=bool(info.get(K.INFO_IS_SUCCESS, False)),
                sim_time_s=float(info.get(K.INFO_SIM_TIME_S, 0.0)),
                failure=str(info.get(K.INFO_FAILURE, "")),
                interventions=self._interventions,
                corrections=self._corrections,
                bifurcation_errors=tuple(self._bifurcation_errors),
                seed=self._seed or 0,
                has_seed=self._seed is not None,
                final_observation=_floats(obs),
                target_distance_mm=float(info.get(K.INFO_TARGET_DISTANCE_MM, 0.0)),
                **_phantom_fields(self._phantom),
            )
        )
        self._in_episode = False


def _phantom_fields(phantom: dict[str, Any]) -> dict[str, Any]:
    """The EpisodeSummary's phantom fields from the env's ``info["phantom"]``."""
    return {
        "phantom": str(phantom.get("name", "")),
        "phantom_sha256": str(phantom.get("sha256", "")),
        "phantom_family": str(phantom.get("family", "")),
        "phantom_seed": int(phantom.get("seed", -1)),
        "phantom_attempt": int(phantom.get("attempt", -1)),
        "phantom_generator": str(phantom.get("version", "")),
    }
