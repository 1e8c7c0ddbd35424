"""Every key name cathlog shares between the env, the recorder, the datasets and the reports.

Spell a key once, here (as ``lerobot/utils/constants.py`` does). The record schema module
imports these; the LeRobot features reuse the LeRobot names below verbatim.
"""

from __future__ import annotations

# --- Gymnasium ids -----------------------------------------------------------------------
ENV_ID = "cathlog/BifurcationNav-v0"
DEFAULT_PHANTOM = "renal"

# --- observation vector: (name, meaning) in order ------------------------------------------
# All fields are dimensionless and roughly in [-1, 1]; the units before normalisation are in
# the comments. The env's docstring repeats the normalisations.
OBS_FIELDS: tuple[tuple[str, str], ...] = (
    ("tip_x", "tip column, px, centred and divided by width/2"),
    ("tip_y", "tip row, px, centred, y up, divided by height/2"),
    ("heading_cos", "cos of the tip heading in the image (x right, y up)"),
    ("heading_sin", "sin of the tip heading in the image"),
    ("bend_offset", "signed bend offset D, px, divided by the catheter's largest offset"),
    ("target_dx", "target minus tip, x, px, divided by the image width"),
    ("target_dy", "target minus tip, y up, px, divided by the image width"),
    ("next_bifurcation", "distance to the next bifurcation ahead, px, /400, clipped to [0, 1]"),
    ("insertion_depth", "inserted length, mm, divided by the entry-to-target route length"),
    ("prev_translation", "previous action's translation, in [-1, 1]"),
    ("prev_rotation", "previous action's rotation, in [-1, 1]"),
    ("step_fraction", "steps taken / max_steps"),
)
OBS_NAMES: tuple[str, ...] = tuple(name for name, _ in OBS_FIELDS)

# --- the route observation: the paper's 12 fields, then where the route goes ----------------------
# The route is planned once per anatomy on the roadmap's centerline graph from the entry to the
# marked target (image mode: cathlog.vision.roadmap.plan_route, never the simulator's ground
# truth; privileged mode: the phantom's centerlines projected into the image). "The next
# junction" is the next junction on the route ahead of the tip, or, off the route, the one where
# the tip left it. Directions are in the image, x right, y up; "left" is counter-clockwise.
ROUTE_FIELDS: tuple[tuple[str, str], ...] = (
    # which way the catheter must turn there: sin > 0 the route turns left of the way in, so
    # the bend must point left (D > 0); sin ~ 0 the route goes straight on past a daughter
    ("route_turn_cos", "cos of the route's way out of the next junction relative to its way in"),
    ("route_turn_sin", "sin of that angle, > 0 turning left (counter-clockwise), in [-1, 1]"),
    # how far the tip's heading (the bend's projected direction) is from that way out
    # the way a tip aimed at the route would most likely take instead (the other way out
    # nearest in angle to the route's): the bend must favour the route over it
    ("route_other_cos", "cos of the other way out nearest the route's, to the way in; 0, 0: none"),
    ("route_other_sin", "sin of that angle, > 0 left"),
    ("route_heading_cos", "cos of the angle from the tip heading to the route's way out there"),
    ("route_heading_sin", "sin of that angle, > 0 when the way out is left of the heading"),
    ("route_junction", "along-vessel distance, tip to that junction's ostium, px, /400, [0, 1]"),
    ("route_off", "along-vessel distance from the tip back to the route, px, /400, [0, 1]"),
    ("route_remaining", "along-vessel distance, tip to the target via the route, px, /400, [0, 1]"),
    ("bend_side", "the bend's side of the image plane: +1 towards the camera, -1 away, 0 unsure"),
)
ROUTE_OBS_NAMES: tuple[str, ...] = OBS_NAMES + tuple(name for name, _ in ROUTE_FIELDS)

# observation versions: the value of EnvConfig.observation, recorded in every recording's config,
# in each dataset's cathlog metadata and in each checkpoint's cathlog-checkpoint.json. A
# checkpoint acts only on the version it was trained on (cathlog.train.checkpoint).
OBS_PAPER12 = "paper12"  # the paper's 12 fields (OBS_FIELDS): every recording before versions
OBS_ROUTE = "route"  # OBS_FIELDS then ROUTE_FIELDS (22 fields)
OBS_VERSIONS: dict[str, tuple[str, ...]] = {OBS_PAPER12: OBS_NAMES, OBS_ROUTE: ROUTE_OBS_NAMES}


def obs_names(version: str) -> tuple[str, ...]:
    """The field names of observation ``version`` (a key of :data:`OBS_VERSIONS`)."""
    return OBS_VERSIONS[version]


def obs_version_of(names: tuple[str, ...] | list[str]) -> str:
    """The observation version whose fields are ``names`` ("" when none is)."""
    for version, known in OBS_VERSIONS.items():
        if tuple(names) == known:
            return version
    return ""


ACTION_NAMES: tuple[str, ...] = ("translation", "rotation")

# --- reward terms: info["reward_<term>"], summed into the env reward ----------------------------
REWARD_TERMS: tuple[str, ...] = ("progress", "rotation", "alignment", "success", "failure")

# --- info keys -----------------------------------------------------------------------------
INFO_IS_SUCCESS = "is_success"
INFO_AT_BIFURCATION = "at_bifurcation"
INFO_VESSEL = "vessel"
INFO_TIP_PX = "tip_px"
INFO_CONTACT_FORCE = "contact_force"
INFO_SIM_TIME_S = "sim_time_s"
INFO_TARGET_DISTANCE_MM = "target_distance_mm"
INFO_FAILURE = "failure"  # "" while none; else "push_limit", "out_of_view" or "max_steps"
INFO_TRUE_POSE = "true_pose"
INFO_PERCEIVED_POSE = "perceived_pose"
INFO_IS_INTERVENTION = "is_intervention"
INFO_POLICY_ACTION = "policy_action"
INFO_SOURCE = "source"
INFO_PHANTOM = "phantom"  # the anatomy: name, path, sha256, family, seed, attempt, version

# values of INFO_SOURCE / the /step message's source field
SOURCE_POLICY = "policy"
SOURCE_EXPERT = "expert"
SOURCE_FUZZY = "fuzzy"

# --- LeRobot feature keys (LeRobot's own names, HIL-SERL's complementary_info keys) ------------
LR_OBS_STATE = "observation.state"
LR_OBS_IMAGE = "observation.images.camera"
LR_ACTION = "action"
LR_REWARD = "next.reward"
LR_DONE = "next.done"
LR_SUCCESS = "next.success"
LR_IS_INTERVENTION = "complementary_info.is_intervention"
LR_POLICY_ACTION = "complementary_info.policy_action"
INFO_PERCEPTION = "perception"  # image mode: ok, source, failure, counters, centerline_px
INFO_EXECUTED_ACTION = "executed_action"  # the normalised action actually executed
INFO_CORRECTION = "correction"  # an expert correction's record (junction, target, loop, steps)
INFO_EXPERT_IMAGE = "expert_image"  # the expert pose image I_expert of that correction

# --- cathlog's own LeRobot features (cathlog/datasets) ------------------------------------------
# Not policy inputs: LeRobot treats only ``observation.*`` and ``action*`` keys as such.
LR_NEXT_OBS_STATE = "next.observation.state"  # s_{t+1}; the episode's final observation at its end
LR_TERMINATED = "next.terminated"  # success or failure: no bootstrap
LR_TRUNCATED = "next.truncated"  # the time limit: bootstrap continues
LR_REWARD_TERMS = "complementary_info.reward_terms"  # info["reward_<term>"], REWARD_TERMS order
LR_FUZZY_ITERATIONS = "complementary_info.fuzzy_iterations"  # fuzzy-loop iterations of the step
LR_FUZZY_CONVERGED = "complementary_info.fuzzy_converged"  # the correction met its tolerance
LR_FUZZY_FINAL_ERROR = "complementary_info.fuzzy_final_error"  # e_trans mm, e_rot deg at its end
LR_FUZZY_NET_MOTION = "complementary_info.fuzzy_net_motion"  # summed commands: mm, deg
LR_SIM_TIME = "complementary_info.sim_time_s"  # simulation time of s_t since the reset, s
LR_RECORDED_STEP = "complementary_info.recorded_step"  # the step's index in its recorded episode
LR_FRAME_AGE = "complementary_info.frame_age"  # steps between s_t and the stored frame (0: its own)
LR_TASK = "task"
INFO_CROSSINGS = "bifurcation_crossings"  # the deviations from the expert pose measured this step
