"""Control: the paper's fuzzy pose controller (and, beside it, the experts and correction loop).

``FuzzyController`` maps a signed translation error (cm) and a rotation error (deg) to a
translation command (mm) and a rotation command (deg), returning every intermediate value in a
``FuzzyResult`` so each iteration of an expert correction can be recorded.

Expert-in-the-loop correction (paper II-C, Algorithm 1 lines 7-13): an ``Expert``
(``OracleExpert``, ``ReplayExpert``, ``HumanExpert``) designates a target pose at a junction,
``CorrectionLoop`` reaches it with the fuzzy controller from perceived poses (a pose source:
``VisionPoseSource`` or ``ground_truth_pose``), and ``ExpertInTheLoop`` makes each correction
one env transition. ``MeasureCrossings`` measures every algorithm's deviation from the
oracle's pose at each junction crossing, without acting. ``make_demonstrator`` builds GAIL's
scripted demonstrator from them.
"""

from cathlog.control.correction import (
    CORRECTION_RULES,
    BendSideEstimator,
    CorrectionConfig,
    CorrectionLoop,
    CorrectionResult,
    CorrectionStep,
    CorrectionSummary,
    rotation_error_deg,
    translation_error_px,
)
from cathlog.control.crossing import CrossingConfig, MeasureCrossings
from cathlog.control.demonstrator import DemonstratorConfig, PushForwardPolicy, make_demonstrator
from cathlog.control.eil import (
    INFO_CORRECTION,
    INFO_EXPERT_IMAGE,
    EILConfig,
    ExpertInTheLoop,
    info_junction,
    zone_junction,
)
from cathlog.control.expert import (
    Expert,
    ExpertTarget,
    Junction,
    OracleConfig,
    OracleExpert,
    ReplayExpert,
    bend_side,
    render_pose,
)
from cathlog.control.fuzzy import (
    DEFAULT_RULES,
    SET_NAMES,
    FuzzyConfig,
    FuzzyController,
    FuzzyInputError,
    FuzzyResult,
    bend_px_to_deg,
    centroid,
    px_to_cm,
    triangular_membership,
)
from cathlog.control.human import HumanExpert, run_human_episode
from cathlog.control.pose_source import (
    PoseReading,
    PoseSource,
    VisionPoseSource,
    ground_truth_pose,
    make_pose_source,
)

__all__ = [
    "CORRECTION_RULES",
    "DEFAULT_RULES",
    "INFO_CORRECTION",
    "INFO_EXPERT_IMAGE",
    "SET_NAMES",
    "BendSideEstimator",
    "CorrectionConfig",
    "CorrectionLoop",
    "CorrectionResult",
    "CorrectionStep",
    "CorrectionSummary",
    "CrossingConfig",
    "DemonstratorConfig",
    "EILConfig",
    "Expert",
    "ExpertInTheLoop",
    "ExpertTarget",
    "FuzzyConfig",
    "FuzzyController",
    "FuzzyInputError",
    "FuzzyResult",
    "HumanExpert",
    "Junction",
    "MeasureCrossings",
    "OracleConfig",
    "OracleExpert",
    "PoseReading",
    "PoseSource",
    "PushForwardPolicy",
    "ReplayExpert",
    "VisionPoseSource",
    "bend_px_to_deg",
    "bend_side",
    "centroid",
    "ground_truth_pose",
    "info_junction",
    "make_demonstrator",
    "make_pose_source",
    "px_to_cm",
    "render_pose",
    "rotation_error_deg",
    "run_human_episode",
    "translation_error_px",
    "triangular_membership",
    "zone_junction",
]
