"""The frame-source seam: the simulator's camera, a recording, anything with frame()/reacquire()."""

from __future__ import annotations

import functools

import numpy as np

from cathlog.control.correction import REASON_CONVERGED, REASON_PERCEPTION, CorrectionLoop
from cathlog.control.pose_source import VisionPoseSource
from cathlog.record import reader
from cathlog.replay.recorded_frames import RecordedFrames
from cathlog.sim.camera_source import SimCamera
from cathlog.sim.env import BifurcationNavEnv
from cathlog.vision import PoseTracker, TrackerConfig, estimate_pose
from cathlog.vision.frame_source import FrameSource
from cathlog.vision.synthetic import draw_catheter_frame


def _states(env: BifurcationNavEnv):
    return env.np_random.bit_generator.state, env._camera_rng.bit_generator.state


def test_the_simulator_is_a_frame_source_whose_helpers_draw_nothing_from_it():
    env = BifurcationNavEnv(obs_mode="privileged")
    env.reset(seed=4)
    camera = SimCamera(env)
    assert isinstance(env, FrameSource) and isinstance(camera, FrameSource)
    first = camera.frame()
    assert camera.frame() is first is env.frame()  # the state's frame, rendered once
    before = _states(env)
    again = camera.reacquire()
    assert _states(env) == before  # a helper's re-acquisition leaves both env streams alone
    assert not np.array_equal(again.image, first.image)  # another grab: other noise
    assert np.array_equal(again.tip_px, first.tip_px)  # of the same state
    env.reset(seed=4)
    camera.reset()  # as at every episode's start: the stream is spawned from the new seed
    assert np.array_equal(camera.reacquire().image, again.image)  # the same seed, the same
    stream = _states(env)[1]
    env.reacquire()
    assert _states(env)[1] != stream  # the env's own re-acquisition draws its camera stream


def test_a_source_that_cannot_reacquire_makes_the_tracker_reuse_at_once():
    good = draw_catheter_frame(bend_deg=25.0)
    bad = np.full(good.frame.shape, 255, np.uint8)
    estimate = functools.partial(estimate_pose, entry_px=good.centerline_px[0])
    tracker = PoseTracker(estimate, lambda: None, TrackerConfig(max_reacquire=2))
    assert tracker.update(good.frame).source == "fresh"
    result = tracker.update(bad)
    assert result.source == "reused" and result.ok
    assert result.counters.reacquisitions == 0 and result.counters.frames == 2


class _Blind:
    """A camera that sees nothing (a lost signal) and counts what it was asked."""

    def __init__(self, shape):
        self.image = np.full(shape, 255, np.uint8)
        self.frames = self.reacquired = 0

    def frame(self):
        self.frames += 1
        return self

    def reacquire(self):
        self.reacquired += 1
        return self


def test_the_correction_loop_takes_its_frames_from_the_source_it_is_given(expert_recording):
    env = BifurcationNavEnv(obs_mode="privileged")
    env.reset(seed=0)
    entry = env.camera.to_px(env.phantom.entry_point)
    blind = _Blind((720, 960))
    loop = CorrectionLoop(pose_source=VisionPoseSource(entry), frames=blind)
    env.begin_step()
    result = loop.run(env, 10.0, np.array([400.0, 300.0]))
    assert result.summary.reason == REASON_PERCEPTION and blind.frames >= 1
    assert blind.reacquired == loop.config.reacquire * blind.frames
    # a recorded frame as the source: the loop perceives the recording, not the simulator
    frames = RecordedFrames(expert_recording)
    first = next(iter(frames.play(0)))
    perception = reader.read_perception(expert_recording).iloc[0]
    loop = CorrectionLoop(pose_source=VisionPoseSource(entry), frames=frames)
    target = np.array([perception["perceived.tip_x_px"], perception["perceived.tip_y_px"]])
    result = loop.run(env, perception["perceived.bend_offset_px"], target)
    assert first.step == 0 and result.summary.reason == REASON_CONVERGED
    assert result.summary.iterations == 0  # the recorded pose is where the target is
