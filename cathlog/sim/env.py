"""``cathlog/BifurcationNav-v0``: steer the catheter from the entry to the target vessel.

A thin Gymnasium layer over the simulator (as ``HopperEnv`` over ``MujocoEnv``): the catheter
(:mod:`cathlog.sim.catheter`) and the camera (:mod:`cathlog.sim.camera`) own the physics and
the pixels; this module adds the observation, the reward and the end of an episode.

**Action** ``Box(-1, 1, (2,))``: ``[translation, rotation]`` scaled by ``max_translation_mm``
and ``max_rotation_deg``. Values outside [-1, 1] are clipped (a policy's squashing may
overshoot by rounding); NaN, infinite or wrongly shaped actions raise :class:`ActionError`.
The robot rotates first, then translates.

**Observation** a float32 vector, field by field in :data:`cathlog.constants.OBS_FIELDS`: tip
position, tip heading, bend offset D, vector to the target, distance to the next bifurcation,
insertion depth, previous action, step fraction. It is computed from a 2D pose — here the
ground truth (``obs_mode="privileged"``); the perception module supplies a perceived pose
through the same :class:`Pose2D` (see :meth:`BifurcationNavEnv.observe`). With
``observation="route"`` the ten :data:`cathlog.constants.ROUTE_FIELDS` follow (where the route
to the marked target goes: :mod:`cathlog.sim.route`, docs/observation.md).

**Reward** (paper III-A: sparse terminal signals plus distance shaping), each term in
``info["reward_<term>"]``:

* ``progress``: ``progress_per_mm`` x decrease of the distance to the target measured along the
  vessel tree (a wrong branch makes it grow);
* ``rotation``: ``-rotation_penalty_per_deg`` x |commanded rotation| (rotational deviation);
* ``alignment``: ``-alignment_penalty`` x (1 - cos(angle between the tip direction and the way
  to the target along the vessel)) / 2 (misalignment);
* ``success``: ``success_bonus`` when the tip is within the target tolerance (terminated);
* ``failure``: ``failure_penalty`` (-150, the paper's) when the cumulative push exceeds
  ``push_limit_mm`` (500 mm) or the tip leaves the field (x < 10 px or x > 900 px at 960 px
  width, scaled with the width; or outside the image rows): terminated; or when
  ``max_steps`` (20) actions have been taken: truncated, since that is a time limit, with the
  paper's penalty still applied (the step fraction in the observation keeps it Markov).

**Anatomy** ``phantom`` is a built-in name, a file, or an anatomy family
(``family:renal``, ``family:renal?pool=50``; :mod:`cathlog.sim.families`): then every
``reset(seed=s)`` runs in the family's anatomy of seed ``s`` (a pool's: seed ``K + s mod N``),
so episode i of a run is reproducible, and ``cathlog phantom generate --seed s`` writes the
same file. A reset without a seed draws the family seed from ``np_random`` first (the one
extra draw a family makes on the physics stream; seeded resets make none). Perception
finds the roadmap's junctions anew for every anatomy. ``info["phantom"]`` (reset and step)
names the anatomy: name, path, SHA-256 of its file and, when generated, the family, seed,
attempt and generator version that regenerate it.

**Random streams** (what ``cathlog replay --mode actions`` reproduces draw for draw):
``np_random`` (seeded by ``reset(seed=...)``) is the physics: at reset the initial base angle
and the camera stream's seed, then only ``sim.act`` (each non-zero translation's slip, each
junction's branch noise). The camera stream draws once per render: the state's frame
(:meth:`frame`, at most once per state) and each re-acquisition of the env's perception
(:meth:`reacquire`). Helpers (experts, the correction loop) take generators of their own
from :meth:`spawn_rng`, which draws from neither.

**Time** each action takes robot time (rotation and translation speeds) plus
``step_overhead_s`` (perception and decision), rounded up to whole camera frames at
``camera_fps``; ``info["sim_time_s"]`` is the episode's time so far (the paper's "Avg. Time").
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.errors import ActionError, CathlogError, ConfigError
from cathlog.sim import families
from cathlog.sim.camera import Camera, CameraConfig, Frame
from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterConfig, CatheterSim
from cathlog.sim.phantom import Phantom
from cathlog.sim.route import PhantomRoute, locate_in_phantom, phantom_route, route_fields
from cathlog.vision.bend_side import BendSideEstimator
from cathlog.vision.perception import Perceiver, PerceptionConfig
from cathlog.vision.roadmap import route_at

NEXT_BIFURCATION_SCALE_PX = 400.0
SIDE_DEADZONE_DEG = 10.0  # bend_side is 0 within this of the image plane (the expert's)
# a pool's anatomies kept built (camera scene, roadmap, route) between resets: the first this
# many drawn stay (measured ~22 MB each at 960x720: a pool of 20 stays whole in ~0.5 GB); a
# larger pool builds the others anew at each reset (evicting would make a pool that cycles
# through its seeds miss every time, as least-recently-used eviction did)
POOL_CACHE = 24


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode; saved with every recording."""

    # built-in name, path to a cathlog.phantom/1 file, or family:NAME[?pool=N[&seed=K]]
    phantom: str = K.DEFAULT_PHANTOM
    obs_mode: str = "image"  # "image": perceived from the frame; "privileged": ground truth
    # the observation's fields (cathlog.constants.OBS_VERSIONS): "paper12" the paper's 12,
    # "route" those and where the route to the target goes (ROUTE_FIELDS, cathlog.sim.route)
    observation: str = K.OBS_PAPER12
    max_steps: int = 20  # the paper: step count exceeding 20 ends the episode
    push_limit_mm: float = 500.0  # the paper: cumulative push over 500 mm ends it
    max_translation_mm: float = 15.0  # action 1.0 = this push per step
    max_rotation_deg: float = 90.0  # action 1.0 = this base rotation per step
    initial_angle_deg: float = 180.0  # base angle at reset drawn uniformly in ± this
    view_x_px: tuple[float, float] = (10.0, 900.0)  # the paper's bounds, for a 960 px width
    bifurcation_zone_mm: float = 10.0  # "at a bifurcation": a branch point this close ahead
    step_overhead_s: float = 1.0  # perception + decision time per step
    camera_fps: float = 10.0  # the paper's camera
    success_bonus: float = 100.0
    failure_penalty: float = -150.0  # the paper's
    progress_per_mm: float = 1.0
    rotation_penalty_per_deg: float = 0.01
    alignment_penalty: float = 1.0
    catheter: CatheterConfig = field(default_factory=CatheterConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)

    def __post_init__(self) -> None:
        if families.is_family(self.phantom):
            try:
                families.parse_family(self.phantom)
            except CathlogError as err:
                raise ConfigError(str(err)) from None
        if self.obs_mode not in ("privileged", "image"):
            raise ConfigError(
                f"obs_mode must be 'privileged' or 'image', got {self.obs_mode!r} (--obs-mode)"
            )
        if self.observation not in K.OBS_VERSIONS:
            raise ConfigError(
                f"observation must be one of {', '.join(map(repr, K.OBS_VERSIONS))}, got "
                f"{self.observation!r} (--observation)"
            )
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be >= 1, got {self.max_steps}")
        for name in ("push_limit_mm", "max_translation_mm", "max_rotation_deg", "camera_fps"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class Pose2D:
    """What the controller knows of the tip, in pixels (col, row) and x-right/y-up vectors."""

    tip_px: np.ndarray  # (2,)
    heading: np.ndarray  # (2,) unit
    bend_offset_px: float  # signed D
    next_bifurcation_px: float  # inf when none ahead

    def as_dict(self) -> dict[str, Any]:
        return {
            "tip_px": [float(self.tip_px[0]), float(self.tip_px[1])],
            "heading": [float(self.heading[0]), float(self.heading[1])],
            "bend_offset_px": float(self.bend_offset_px),
            "next_bifurcation_px": float(self.next_bifurcation_px),
        }


class BifurcationNavEnv(gym.Env):
    """Navigate from the entry to the target through the phantom's bifurcations."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        phantom: Phantom | str | None = None,
        **overrides: Any,
    ):
        """``phantom``: a loaded :class:`Phantom`, or a name/path/family (then it overrides
        the config's); other keyword arguments override fields of ``config``."""
        if isinstance(phantom, str):
            overrides["phantom"], phantom = phantom, None
        elif isinstance(phantom, Phantom):
            overrides["phantom"] = phantom.path
        config = replace(config or EnvConfig(), **overrides)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": config.camera_fps}
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.obs_names = K.obs_names(config.observation)
        n = len(self.obs_names)
        # every field is normalised to about [-1, 1]; the insertion depth can reach a few route
        # lengths before the push limit ends the episode, so the bounds leave room
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (n,), np.float32)
        self._camera_rng = np.random.default_rng(0)
        # an anatomy family: a new anatomy per reset (the one of seed 0 until the first)
        self.family = None
        if phantom is None and families.is_family(config.phantom):
            self.family = families.parse_family(config.phantom)
        self.generated: families.Generated | None = None  # the current anatomy, if drawn
        self._anatomies: dict[int, tuple] = {}  # pool seed -> built parts (POOL_CACHE)
        self._side = None  # image mode, route observation: the bend's side from the encoder
        if config.observation == K.OBS_ROUTE and config.obs_mode == "image":
            cat = config.catheter
            self._side = BendSideEstimator(cat.backlash_deg, cat.rotation_lag)
        if self.family is not None:
            self._draw_anatomy(self.family.phantom_seed(0))
        else:
            self.set_phantom(phantom or load_phantom(config.phantom))
        self._clear_episode()

    def set_phantom(self, phantom: Phantom) -> None:
        """Run in ``phantom`` from the next reset on (the simulator, the camera's scene and the
        perception's roadmap are built for it); an env on a family stops drawing anatomies."""
        self.family, self.generated = None, None
        self._use(phantom, CatheterSim(phantom, self.config.catheter), *self._build(phantom))

    def _build(self, phantom: Phantom) -> tuple:
        """The camera, the perceiver (the roadmap is found here) and, with the route
        observation, the route of ``phantom`` (planned once per anatomy)."""
        config = self.config
        camera = Camera(phantom, config.camera)
        perceiver = None
        route = None
        if config.obs_mode == "image":
            perceiver = Perceiver(
                config.perception,
                entry_px=camera.to_px(phantom.entry_point),
                bend_px=config.catheter.bend_length_mm / camera.spec.mm_per_px,
                vessel_mask=camera.vessel_mask,
                source=self,  # the env is the simulator's frame source: frame(), reacquire()
                roadmap=camera.roadmap() if config.perception.junctions == "roadmap" else None,
            )
        if config.observation == K.OBS_ROUTE:
            if perceiver is None:  # ground truth: the phantom's route, as the camera sees it
                route = phantom_route(phantom, camera.to_px, camera.spec.mm_per_px)
            elif perceiver.junction_map is not None:  # from the roadmap to the marked target
                # on the route within the bend's largest offset of it (plus the tip's width)
                near = (config.catheter.max_offset_mm + config.catheter.diameter_mm) / (
                    camera.spec.mm_per_px
                )
                route = perceiver.junction_map.route_to(
                    camera.to_px(phantom.target_point), near_px=near
                )
        return camera, perceiver, route

    def _use(
        self, phantom: Phantom, sim: CatheterSim, camera: Camera, perceiver, route=None
    ) -> None:
        config = self.config
        self.phantom, self.sim, self.camera, self.perceiver = phantom, sim, camera, perceiver
        self._route_plan = route
        spec = camera.spec
        self._view = (
            config.view_x_px[0] * spec.width_px / 960.0,
            config.view_x_px[1] * spec.width_px / 960.0,
        )
        self._target_px = camera.to_px(phantom.target_point)
        self._route = set(phantom.route())
        self._route_length = phantom.route_length()
        self._max_offset_px = config.catheter.max_offset_mm / spec.mm_per_px
        self._phantom_info = phantom_info(phantom, self.generated)

    def _draw_anatomy(self, seed: int) -> None:
        """Switch to the family's anatomy of ``seed`` (a pool's first POOL_CACHE stay built)."""
        if self.generated is not None and self.generated.seed == seed:
            return
        cached = self._anatomies.get(seed)
        if cached is None:
            generated = families.generate(self.family.family, seed)
            phantom = generated.phantom
            sim = CatheterSim(phantom, self.config.catheter)
            cached = (generated, sim, *self._build(phantom))
            if self.family.pool and len(self._anatomies) < POOL_CACHE:
                self._anatomies[seed] = cached
        self.generated = cached[0]
        self._use(cached[0].phantom, *cached[1:])

    # --- Gymnasium API -----------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.family is not None:
            # the anatomy follows the episode's seed; without one, the env's generator
            episode_seed = seed if seed is not None else int(self.np_random.integers(2**62))
            self._draw_anatomy(self.family.phantom_seed(episode_seed))
        angle = self.config.initial_angle_deg * (2 * self.np_random.random() - 1)
        self.sim.reset(math.radians(angle))
        # The camera gets its own stream, so that rendering or not never changes the physics.
        self._camera_rng = np.random.default_rng(int(self.np_random.integers(2**62)))
        self._clear_episode()
        if self.perceiver is not None:
            self.perceiver.reset()
        if self._side is not None:
            self._side.start(self.encoder_deg())
        self._distance = self._tree_distance()
        obs = self.observe(self._pose_for_obs())
        return obs, self._info({t: 0.0 for t in K.REWARD_TERMS}, failure="")

    def step(self, action):
        a = self._check_action(action)
        self.begin_step()
        self.move(
            float(a[0]) * self.config.max_translation_mm, float(a[1]) * self.config.max_rotation_deg
        )
        return self.end_step(a)

    # --- a step as a transaction of robot moves --------------------------------------------------
    # ``step(action)`` is one move. An expert correction (Algorithm 1, lines 7-13) is several
    # closed-loop moves inside one step: ``begin_step()``, then ``move()`` per fuzzy iteration
    # (perceiving ``frame()`` in between), then ``end_step(executed_action)``, which rewards the
    # whole correction as one transition.

    def begin_step(self) -> None:
        self._step_rotation_deg = 0.0
        self._step_moves = 0
        self.sim.state.events = []

    def move(
        self, translation_mm: float, rotation_deg: float, overhead_s: float | None = None
    ) -> float:
        """One robot motion (rotate, then translate) inside the current step; returns the
        simulated time it took (s), rounded up to whole camera frames. ``overhead_s`` is the
        perception and decision time added (default ``step_overhead_s``)."""
        if not (math.isfinite(translation_mm) and math.isfinite(rotation_deg)):
            raise ActionError(
                f"robot move must be finite, got translation {translation_mm} mm, rotation "
                f"{rotation_deg} deg; check the controller that produced it"
            )
        c = self.config
        extra = c.step_overhead_s if overhead_s is None else overhead_s
        duration = self.sim.act(translation_mm, rotation_deg, self.np_random) + extra
        if self._side is not None:
            self._side.moved(self.encoder_deg())
        frames = math.ceil(duration * c.camera_fps - 1e-9)
        self._sim_frames += frames
        self._frame = None
        self._step_rotation_deg += abs(rotation_deg)
        self._step_moves += 1
        return frames / c.camera_fps

    def end_step(self, executed_action: np.ndarray):
        """Close the step: reward, termination and info for everything moved since
        ``begin_step()``. ``executed_action`` (normalised, shape (2,)) is what the transition
        reports as its action."""
        c = self.config
        self._steps += 1
        self._prev_action = np.clip(np.asarray(executed_action, np.float32), -1.0, 1.0)
        pose = self.sim.pose()
        distance = self._tree_distance()
        terms = {t: 0.0 for t in K.REWARD_TERMS}
        terms["progress"] = c.progress_per_mm * (self._distance - distance)
        terms["rotation"] = -c.rotation_penalty_per_deg * self._step_rotation_deg
        terms["alignment"] = -c.alignment_penalty * (1.0 - float(pose.direction @ self._way())) / 2
        self._distance = distance

        true = self.true_pose()
        failure = ""
        success = self.target_distance_mm() <= self.phantom.target.tolerance_mm
        if success:
            terms["success"] = c.success_bonus
        elif self.sim.state.pushed_total > c.push_limit_mm:
            failure = "push_limit"
        elif not self._in_view(true.tip_px):
            failure = "out_of_view"
        elif self._steps >= c.max_steps:
            failure = "max_steps"
        if failure:
            terms["failure"] = c.failure_penalty
        terminated = success or failure in ("push_limit", "out_of_view")
        truncated = failure == "max_steps"
        reward = float(sum(terms.values()))
        self._return += reward
        obs = self.observe(self._pose_for_obs())
        return obs, reward, terminated, truncated, self._info(terms, failure)

    def render(self):
        if self.render_mode == "rgb_array":
            return np.repeat(self.frame().image[:, :, None], 3, axis=2)
        return None

    # --- the seams -----------------------------------------------------------------------------

    def frame(self) -> Frame:
        """The camera frame of the current state, rendered once per step."""
        if self._frame is None:
            self._frame = self.camera.render(self.sim, self._camera_rng)
        return self._frame

    def reacquire(self) -> Frame:
        """A fresh frame of the same state (the robot pauses and grabs another image); it
        becomes the state's frame (the one recorded). With :meth:`frame`, this makes the env
        a :class:`~cathlog.vision.frame_source.FrameSource` for its own perception."""
        self._frame = self.camera.render(self.sim, self._camera_rng)
        return self._frame

    def spawn_rng(self) -> np.random.Generator:
        """An independent generator for a helper (an expert's rendering, the correction loop's
        re-acquisitions), spawned from the episode's seed sequence: it draws nothing from
        ``np_random``, so what helpers draw never shifts the physics stream, and recorded
        moves replay draw for draw (``cathlog replay --mode actions``). Each call gives the
        next child, so helpers that spawn in the same order get the same generators."""
        return self.np_random.spawn(1)[0]

    def _pose_for_obs(self) -> Pose2D:
        """The pose the observation is made of: ground truth, or perceived in image mode."""
        if self.perceiver is None:
            return self.true_pose()
        self._perceived = self.perceiver.perceive(self.frame().image)
        est = self._perceived.estimate
        if est.ok:
            pose = Pose2D(
                est.tip_px, est.heading, est.bend_offset_px, self._perceived.next_bifurcation_px
            )
        elif self._last_perceived_pose is not None:
            pose = self._last_perceived_pose  # lost since the start of the run: hold the last
        else:  # nothing seen yet this episode: the catheter is at the entry, as inserted
            pose = Pose2D(
                self.camera.to_px(self.phantom.entry_point), np.array([1.0, 0.0]), 0.0, math.inf
            )
        self._last_perceived_pose = pose
        return pose

    def encoder_deg(self) -> float:
        """The robot's base rotation since the reset as its encoder reads it, deg (whole
        counts of ``catheter.encoder_counts_per_rev``); the tip follows it through the
        backlash."""
        return self.sim.encoder_count() * 360.0 / self.config.catheter.encoder_counts_per_rev

    @property
    def perceived(self):
        """The last :class:`~cathlog.vision.perception.Perceived` (image mode), else None."""
        return self._perceived

    def true_pose(self) -> Pose2D:
        """Ground truth as a :class:`Pose2D`, without rendering."""
        pose = self.sim.pose()
        spec = self.camera.spec
        heading, _shaft, offset_mm = pose.in_image()
        offset_px = offset_mm / spec.mm_per_px
        ahead = self.next_branch_mm()
        return Pose2D(
            tip_px=self.camera.to_px(pose.tip),
            heading=heading,
            bend_offset_px=offset_px,
            next_bifurcation_px=ahead / spec.mm_per_px,
        )

    def observe(self, pose: Pose2D) -> np.ndarray:
        """The observation vector for a 2D pose (true or perceived): see OBS_FIELDS."""
        spec = self.camera.spec
        w, h = spec.width_px, spec.height_px
        tx, ty = float(pose.tip_px[0]), float(pose.tip_px[1])
        a = self._prev_action
        obs = (
            (tx - w / 2) / (w / 2),
            (h / 2 - ty) / (h / 2),
            float(pose.heading[0]),
            float(pose.heading[1]),
            pose.bend_offset_px / self._max_offset_px,
            (self._target_px[0] - tx) / w,
            (ty - self._target_px[1]) / w,
            min(1.0, pose.next_bifurcation_px / NEXT_BIFURCATION_SCALE_PX),
            self.sim.state.depth / self._route_length,
            float(a[0]),
            float(a[1]),
            self._steps / self.config.max_steps,
        )
        if self.config.observation == K.OBS_ROUTE:
            obs = obs + self._route_obs(pose)
        return np.array(obs, dtype=np.float32)

    def _route_obs(self, pose: Pose2D) -> tuple[float, ...]:
        """The ROUTE_FIELDS of ``pose`` (cathlog.sim.route): image mode locates the perceived
        tip on the roadmap's route (held when it is off the roadmap) and estimates the bend's
        side from the encoder and the perceived D; privileged mode uses the ground truth."""
        plan = self._route_plan
        if isinstance(plan, PhantomRoute):
            arc, off = locate_in_phantom(plan, self.phantom, self.sim.tip_vessel, self.sim.tip_arc)
            self._route_at = route_at(plan.route, arc, off)
            side = _bend_side(self.sim.state.tip_angle)
        else:
            found = plan.locate(pose.tip_px) if plan is not None else None
            if found is not None:
                self._route_at = route_at(plan.route, *found)
            self._side.observe(pose.bend_offset_px)
            side = self._side.side(SIDE_DEADZONE_DEG)
        return (*route_fields(self._route_at, pose.heading), float(side))

    def next_branch_mm(self) -> float:
        """Arc distance (mm) from the tip to the next branch point ahead in its vessel (inf)."""
        vessel, arc = self.sim.tip_vessel, self.sim.tip_arc
        for b, _child in self.phantom.branches.get(vessel, ()):
            if b > arc:
                return b - arc
        return math.inf

    @property
    def sim_time_s(self) -> float:
        """Simulation time (s) since reset: whole camera frames, never the wall clock."""
        return self._sim_frames / self.config.camera_fps

    @property
    def sim_time_ns(self) -> int:
        """Simulation time since reset in integer ns (for recording log times)."""
        return round(self._sim_frames * 1e9 / self.config.camera_fps)

    def target_distance_mm(self) -> float:
        return float(np.linalg.norm(self.sim.pose().tip - self.phantom.target_point))

    # --- internals -----------------------------------------------------------------------------

    def _clear_episode(self) -> None:
        self._steps = 0
        self._sim_frames = 0  # sim time in whole camera frames, so times stay exact
        self._return = 0.0
        self._prev_action = np.zeros(2, np.float32)
        self._frame: Frame | None = None
        self._distance = 0.0
        self._step_rotation_deg = 0.0
        self._step_moves = 0
        self._perceived = None
        self._last_perceived_pose: Pose2D | None = None
        self._route_at = None  # the route observation's last location of the tip

    def _check_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ActionError(
                f"action must have shape (2,) = [translation, rotation] in [-1, 1], got shape "
                f"{a.shape}; pass one action per step (no batch axis)"
            )
        if not np.all(np.isfinite(a)):
            raise ActionError(
                f"action must be finite, got {a.tolist()}; a NaN usually means the policy's "
                "network diverged (check the learning rate and the reward scale)"
            )
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _tree_distance(self) -> float:
        t = self.phantom.target
        return self.phantom.tree_distance(self.sim.tip_vessel, self.sim.tip_arc, t.vessel, t.arc_mm)

    def _way(self) -> np.ndarray:
        """Unit direction, at the tip, of the way to the target along the vessels."""
        vessel, arc = self.sim.tip_vessel, self.sim.tip_arc
        v = self.phantom.vessels[vessel]
        t = self.phantom.target
        forward = vessel == t.vessel and arc < t.arc_mm
        if vessel in self._route and vessel != t.vessel:
            forward = True  # on the route before the target vessel: keep going
        return v.tangent(arc) if forward else -v.tangent(arc)

    def _in_view(self, tip_px: np.ndarray) -> bool:
        x, y = float(tip_px[0]), float(tip_px[1])
        return self._view[0] <= x <= self._view[1] and 0.0 <= y <= self.camera.spec.height_px

    def _info(self, terms: dict[str, float], failure: str) -> dict[str, Any]:
        info: dict[str, Any] = {f"reward_{t}": v for t, v in terms.items()}
        pose = self.sim.pose()
        ahead = self.next_branch_mm()
        info[K.INFO_IS_SUCCESS] = terms["success"] > 0
        info[K.INFO_AT_BIFURCATION] = ahead <= self.config.bifurcation_zone_mm
        if self.perceiver is not None:
            # detection from the image: the perceived tip near a roadmap bifurcation ahead
            zone_px = self.config.bifurcation_zone_mm / self.camera.spec.mm_per_px
            perceived = self._last_perceived_pose
            info[K.INFO_AT_BIFURCATION] = perceived.next_bifurcation_px <= zone_px
            info[K.INFO_TRUE_POSE] = self.true_pose().as_dict()
            info[K.INFO_PERCEIVED_POSE] = perceived.as_dict()
            info[K.INFO_PERCEPTION] = self._perceived.summary()
        info[K.INFO_VESSEL] = pose.vessel
        info[K.INFO_TIP_PX] = self.camera.to_px(pose.tip)
        info[K.INFO_CONTACT_FORCE] = pose.contact_force
        info[K.INFO_SIM_TIME_S] = self.sim_time_s
        info[K.INFO_TARGET_DISTANCE_MM] = self.target_distance_mm()
        info[K.INFO_FAILURE] = failure
        info["step"] = self._steps
        info["episode_return"] = self._return
        info["pushed_mm"] = self.sim.state.pushed_total
        info["branch_events"] = list(self.sim.state.events)
        info[K.INFO_EXECUTED_ACTION] = self._prev_action.copy()
        info["moves"] = self._step_moves
        info[K.INFO_PHANTOM] = dict(self._phantom_info)  # a fresh dict: users keep infos
        return info


def phantom_info(phantom: Phantom, generated: families.Generated | None = None) -> dict[str, Any]:
    """What names an anatomy in ``info["phantom"]`` and the recordings: its name, where it
    came from, the SHA-256 of its file and, for a generated one, what regenerates it (family,
    seed, attempt, generator version; "" / -1 otherwise)."""
    provenance = generated.provenance() if generated is not None else {}
    if not provenance:  # a generated file loaded by path still says where it came from
        provenance = {
            k: v for k, v in (families.provenance_of(phantom) or {}).items() if k != "params"
        }
    return {
        "name": phantom.name,
        "path": phantom.path,
        "sha256": hashlib.sha256(phantom.source.encode()).hexdigest(),
        "family": str(provenance.get("family", "")),
        "seed": int(provenance.get("seed", -1)),
        "attempt": int(provenance.get("attempt", -1)),
        "version": str(provenance.get("version", "")),
    }


def _bend_side(theta_rad: float) -> int:
    """The ground truth of ``bend_side``: +1 towards the camera (sin θ > 0), -1 away, 0 within
    SIDE_DEADZONE_DEG of the image plane (as cathlog.control.expert.bend_side)."""
    s = math.sin(theta_rad)
    return 0 if abs(s) <= math.sin(math.radians(SIDE_DEADZONE_DEG)) else (1 if s > 0 else -1)
