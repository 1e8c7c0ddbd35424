"""Control: the paper's fuzzy pose controller (and, beside it, the experts and correction loop).

``FuzzyController`` maps a signed translation error (cm) and a rotation error (deg) to a
translation command (mm) and a rotation command (deg), returning every intermediate value in a
``FuzzyResult`` so each iteration of an expert correction can be recorded.
"""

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

__all__ = [
    "DEFAULT_RULES",
    "SET_NAMES",
    "FuzzyConfig",
    "FuzzyController",
    "FuzzyInputError",
    "FuzzyResult",
    "bend_px_to_deg",
    "centroid",
    "px_to_cm",
    "triangular_membership",
]
