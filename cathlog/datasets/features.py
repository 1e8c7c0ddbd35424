"""The LeRobot features of a cathlog dataset and the frame dict of one recorded step.

A frame is one env step ``t`` (LeRobot's ``observation`` / ``action`` / ``next.*``
convention, the same as the recording's ``/step``): the state ``s_t`` and its camera image, the
action executed (the expert's or the fuzzy controller's while it corrects), the reward
``r_t`` and the end flags that followed, and ``s_{t+1}`` so that loading needs no MCAP.

Camera images. The recorded frames are 8-bit grayscale (mono8, 960x720); LeRobot stores
uint8 images only as 3-channel RGB (its PNG writer refuses single-channel uint8, its video
encoder reads RGB), so a gray frame is stored as R = G = B. With ``images="image"`` the PNGs
are lossless: loading returns the recorded pixels exactly (channel 0 of the float image x
255). Images keep the recorded size unless ``image_scale`` < 1 (cv2 INTER_AREA), which is
then no longer an exact round trip.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from cathlog import constants as K
from cathlog.datasets.recordings import Episode, Outcome
from cathlog.record import schema as s

IMAGE_MODES = ("video", "image", "none")
_IMAGE_NAMES = ["height", "width", "channels"]


def image_shape(recorded: tuple[int, ...], scale: float = 1.0) -> tuple[int, int, int]:
    """(H, W, 3) of the stored image of a recorded frame of shape (H, W) or (H, W, 3)."""
    height, width = recorded[:2]
    if scale != 1.0:
        height, width = max(1, round(height * scale)), max(1, round(width * scale))
    return (height, width, 3)


def to_rgb(frame: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """A recorded frame as the stored (H, W, 3) uint8 image (gray copied into R, G and B)."""
    height, width = shape[:2]
    if frame.shape[:2] != (height, width):
        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
    return np.ascontiguousarray(frame)


def observation_meta(obs_names: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """The dataset's observation layout for its cathlog metadata: the field names of
    ``observation.state`` and their observation version (cathlog.constants.OBS_VERSIONS;
    "" for names no version has), so a dataset says which env fields it holds."""
    return {"obs_version": K.obs_version_of(obs_names), "obs_names": list(obs_names)}


def _vector(dtype: str, names: tuple[str, ...] | list[str]) -> dict[str, Any]:
    return {"dtype": dtype, "shape": (len(names),), "names": list(names)}


def build_features(
    names: dict[str, tuple[str, ...]], image: tuple[int, int, int] | None, images: str
) -> dict[str, dict[str, Any]]:
    """LeRobot's ``features`` for recordings with these element ``names`` (see the reader).

    ``image`` is the stored (H, W, 3) shape, or None with ``images="none"``.
    """
    obs, act = names[s.KEY_OBS_NAMES], names[s.KEY_ACTION_NAMES]
    features: dict[str, dict[str, Any]] = {
        K.LR_OBS_STATE: _vector("float32", obs),
        K.LR_ACTION: _vector("float32", act),
        K.LR_REWARD: _vector("float32", ["reward"]),
        K.LR_DONE: _vector("bool", ["done"]),
        K.LR_TERMINATED: _vector("bool", ["terminated"]),
        K.LR_TRUNCATED: _vector("bool", ["truncated"]),
        K.LR_SUCCESS: _vector("bool", ["success"]),
        K.LR_NEXT_OBS_STATE: _vector("float32", obs),
        K.LR_IS_INTERVENTION: _vector("bool", ["is_intervention"]),
        K.LR_POLICY_ACTION: _vector("float32", act),
        K.LR_REWARD_TERMS: _vector("float32", names[s.KEY_REWARD_TERMS]),
        K.LR_FUZZY_ITERATIONS: _vector("int64", ["iterations"]),
        K.LR_FUZZY_CONVERGED: _vector("bool", ["converged"]),
        K.LR_FUZZY_FINAL_ERROR: _vector("float32", ["e_trans_mm", "e_rot_deg"]),
        K.LR_FUZZY_NET_MOTION: _vector("float32", ["translation_mm", "rotation_deg"]),
        K.LR_SIM_TIME: _vector("float32", ["sim_time_s"]),
        K.LR_RECORDED_STEP: _vector("int64", ["step"]),
    }
    if images != "none":
        assert image is not None, "an image shape is needed to store images"
        features[K.LR_OBS_IMAGE] = {"dtype": images, "shape": image, "names": _IMAGE_NAMES}
        features[K.LR_FRAME_AGE] = _vector("int64", ["steps"])
    return features


def _f32(values: Any) -> np.ndarray:
    return np.asarray(values, dtype=np.float32).reshape(-1)


def step_frames(
    episode: Episode, keep: list[int], names: dict[str, tuple[str, ...]], task: str
) -> dict[int, dict[str, Any]]:
    """The frame dicts (without the image) of the kept steps of one episode."""
    terms = names[s.KEY_REWARD_TERMS]
    after = episode.next_observations()
    out: dict[int, dict[str, Any]] = {}
    for k in keep:
        step = episode.steps[k]
        done = step.terminated or step.truncated
        fuzzy = episode.outcomes.get(k, Outcome())
        out[k] = {
            K.LR_OBS_STATE: _f32(step.observation),
            K.LR_ACTION: _f32(step.action),
            K.LR_REWARD: _f32([step.reward]),
            K.LR_DONE: np.array([done]),
            K.LR_TERMINATED: np.array([step.terminated]),
            K.LR_TRUNCATED: np.array([step.truncated]),
            K.LR_SUCCESS: np.array([step.is_success]),
            K.LR_NEXT_OBS_STATE: _f32(after[k]),
            K.LR_IS_INTERVENTION: np.array([step.is_intervention]),
            # recordings that carry no proposal: the policy's action was the one executed
            K.LR_POLICY_ACTION: _f32(step.policy_action or step.action),
            K.LR_REWARD_TERMS: _f32([step.reward_terms.get(t, 0.0) for t in terms]),
            K.LR_FUZZY_ITERATIONS: np.array([fuzzy.iterations], dtype=np.int64),
            K.LR_FUZZY_CONVERGED: np.array([fuzzy.converged]),
            K.LR_FUZZY_FINAL_ERROR: _f32([fuzzy.e_trans_final_mm, fuzzy.e_rot_final_deg]),
            K.LR_FUZZY_NET_MOTION: _f32([fuzzy.translation_mm, fuzzy.rotation_deg]),
            K.LR_SIM_TIME: _f32([step.sim_time_s]),
            K.LR_RECORDED_STEP: np.array([step.step], dtype=np.int64),
            K.LR_TASK: task,
        }
    return out
