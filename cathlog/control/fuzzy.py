"""The paper's fuzzy pose controller: (e_trans, e_rot) in, (translation, rotation) command out.

Paper, "Fuzzy Control based on Expert Correction" (eq. 6-9) and "Implementation Details":

- Inputs. ``e_trans`` in cm and ``e_rot`` in deg, each fuzzified into five sets NL, NS, Z, PS,
  PL by triangular memberships (eq. 6) with centres {-2, -1, 0, 1, 2} cm, half-width 1 cm,
  and {-60, -30, 0, 30, 60} deg, half-width 30 deg.
- Signed translation error. The paper writes ``e_trans = ||P_target - P_current||_2`` (never
  negative) yet gives it negative sets. We use a *signed* error: positive when the target lies
  ahead of the tip along the vessel (push), negative when it lies behind (pull back); its
  magnitude is the paper's distance. ``e_rot = D_target - D_current`` is signed already.
- Saturation. Inputs are clipped to the outermost centres ([-2, 2] cm, [-60, 60] deg) before
  fuzzification, so NL and PL act as shoulders: an error beyond them is "fully large". This is
  also what scikit-fuzzy does with a universe that ends at the outermost centres (its
  ``np.interp`` holds the edge value and ``clip_to_bounds`` clips the input).
- Rules. One rule per (trans set, rot set) pair, 25 in all; activation = min (eq. 7). The
  default table (``DEFAULT_RULES``) steers rotation by ``e_rot`` alone (output set = input
  set) and translation by ``e_trans``, shrunk one set towards Z while ``e_rot`` is NS/PS and
  set to Z while it is NL/PL, so the catheter does not push with a wrongly oriented bend.
- Output sets (the paper gives none; our choice, all in ``FuzzyConfig``). Five triangles per
  output, same shape as the inputs: translation command centres {-5, -2.5, 0, 2.5, 5} mm,
  half-width 2.5 mm (a full-scale 2 cm error asks for a 5 mm step, i.e. the loop closes about
  a quarter of the distance per iteration, slow enough for 10 fps imaging); rotation command
  centres {-30, -15, 0, 15, 30} deg, half-width 15 deg (about half the rotation error per
  step, so the bend settles without overshoot if the robot's rotation maps about 1:1 to
  e_rot). A positive output has the sign of its error: push forward,
  or rotate so that D grows.
- Aggregation and defuzzification. Each output set is clipped at the max of the activations
  of the rules that name it (eq. 8), the clipped sets are combined by max over a sampled
  output universe, and the crisp command is the centroid of that aggregated function. The
  universe spans the outermost triangles whole ([-7.5, 7.5] mm, [-45, 45] deg), so one fully
  active set defuzzifies exactly to its centre. This is scikit-fuzzy's Mamdani ``centroid``;
  with the default 1001 samples it agrees with ``skfuzzy.control`` within 2e-4 mm and deg
  (scikit-fuzzy adds the clip points to the universe; we sample finely instead).

Monotonicity. The rotation command grows with e_rot everywhere. The translation command grows
with e_trans exactly while e_rot sits on a set centre (0, ±30, ±60 deg); in between, max
aggregation lets the clip level of Z dip where a rule row switches between a moving set and
Z, so the command can fall by up to 0.14 mm (of 5 mm) as e_trans grows. This is Mamdani's max
(eq. 8), not a sampling artefact: scikit-fuzzy gives the same dip.

How this relates to eq. 9: printed, eq. 9 (``u* = Σ μ_i m_i / Σ μ_i``) is a weighted mean of
the output set centres ``m_i`` with their clip levels ``μ_i`` as weights. The centroid of the
aggregated function instead weights each set by the *area* it keeps after clipping
(``w μ (2 - μ)`` for a lone triangle) and counts overlapping parts once. Both give ``m_i``
when a single set fires; with the default sets they differ by at most 0.15 mm and 0.62 deg
(under 7 % of an output half-width).
``FuzzyConfig(defuzzification="weighted_mean")`` computes eq. 9 as printed.

Pixel mappings of the paper: ``px_to_cm`` (215 px = 2.5 cm) and ``bend_px_to_deg``
(``e = (80 - E) x 1.125 deg/px``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from cathlog.errors import CathlogError, ConfigError

SET_NAMES: tuple[str, ...] = ("NL", "NS", "Z", "PS", "PL")

# Default rule table. Rows: e_trans set NL..PL; columns: e_rot set NL..PL.
_DEFAULT_OUT_TRANS = (
    ("Z", "NS", "NL", "NS", "Z"),  # e_trans NL: pull back, less while mis-oriented
    ("Z", "Z", "NS", "Z", "Z"),  # e_trans NS
    ("Z", "Z", "Z", "Z", "Z"),  # e_trans Z: hold the depth
    ("Z", "Z", "PS", "Z", "Z"),  # e_trans PS
    ("Z", "PS", "PL", "PS", "Z"),  # e_trans PL: push, less while mis-oriented
)
# Rotation follows e_rot alone: the bend orientation does not depend on the depth error.
_DEFAULT_OUT_ROT = tuple(SET_NAMES for _ in SET_NAMES)

DEFAULT_RULES: tuple[tuple[str, str, str, str], ...] = tuple(
    (t, r, _DEFAULT_OUT_TRANS[i][j], _DEFAULT_OUT_ROT[i][j])
    for i, t in enumerate(SET_NAMES)
    for j, r in enumerate(SET_NAMES)
)


class FuzzyInputError(CathlogError, ValueError):
    """An error fed to the fuzzy controller that is NaN, infinite or not a number."""


def triangular_membership(e, centers: np.ndarray, half_width: float | np.ndarray) -> np.ndarray:
    """Paper eq. 6: membership of ``e`` in triangles of the given centres and half-width.

    ``e`` of shape (...), ``centers`` of shape (K,), both in one unit (cm, deg or mm);
    returns shape (..., K) in [0, 1]. ``centers`` and ``half_width`` may carry leading axes
    that broadcast against ``e`` (the controller stacks its two variables that way).
    """
    distance = np.abs(np.asarray(e, dtype=float)[..., None] - centers)
    return np.maximum(0.0, 1.0 - distance / half_width)


def centroid(universe: np.ndarray, membership: np.ndarray) -> np.ndarray:
    """Centroid of a membership sampled on ``universe`` (shape (N,)), linear between samples.

    ``membership`` has shape (..., N); returns shape (...). Exact for the piecewise-linear
    interpolant, as ``skfuzzy.defuzzify.centroid`` (whose per-segment loop this vectorises).
    """
    x0, dx = universe[:-1], np.diff(universe)
    y1, y2 = membership[..., :-1], membership[..., 1:]
    area = 0.5 * dx * (y1 + y2)
    # A trapezoid's first moment about x0 is dx² (y1 + 2 y2) / 6: no division, no special cases.
    moment = x0 * area + dx**2 * (y1 + 2.0 * y2) / 6.0
    return moment.sum(axis=-1) / area.sum(axis=-1)


def px_to_cm(d_px, *, full_scale_px: float = 215.0, full_scale_cm: float = 2.5):
    """Paper's calibrated translation mapping, linear: D in [0, 215] px -> d in [0, 2.5] cm.

    ``d_px`` is a distance in image px (scalar or array; the sign is kept). Returns cm.
    ``full_scale_px`` px correspond to ``full_scale_cm`` cm (the paper's 215 px = 2.5 cm).
    """
    if not (full_scale_px > 0 and math.isfinite(full_scale_px)):
        raise ConfigError(f"full_scale_px = {full_scale_px!r}; expected a finite number > 0")
    if not (full_scale_cm > 0 and math.isfinite(full_scale_cm)):
        raise ConfigError(f"full_scale_cm = {full_scale_cm!r}; expected a finite number > 0")
    return np.asarray(d_px, dtype=float) * (full_scale_cm / full_scale_px)


def bend_px_to_deg(e_px, *, e_max_px: float = 80.0, deg_per_px: float | None = None):
    """Paper's rotation mapping: bend offset E in [0, E_max] px -> e = (E_max - E) x deg_per_px.

    ``e_px`` is the projected bend offset in px (scalar or array); returns deg, 0 deg at
    ``E = e_max_px`` (bend fully in the image plane) and 90 deg at ``E = 0``. The paper's
    catheter has ``e_max_px = 80`` and 1.125 deg/px; ``deg_per_px=None`` derives it as
    ``90 / e_max_px`` (1.125 at the default), so a catheter with another largest offset only
    needs ``e_max_px``. Pass ``deg_per_px`` to override.
    """
    if not (e_max_px > 0 and math.isfinite(e_max_px)):
        raise ConfigError(f"e_max_px = {e_max_px!r}; expected the largest bend offset, px > 0")
    if deg_per_px is None:
        deg_per_px = 90.0 / e_max_px
    elif not (deg_per_px > 0 and math.isfinite(deg_per_px)):
        raise ConfigError(f"deg_per_px = {deg_per_px!r}; expected a finite number > 0 or None")
    return (e_max_px - np.asarray(e_px, dtype=float)) * deg_per_px


def _check_sets(name: str, centers, half_name: str, half_width: float, *, cover: bool):
    """Validate one variable's five centres and half-width; return the centres as a tuple."""
    try:
        values = tuple(float(c) for c in centers)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {centers!r}; expected {len(SET_NAMES)} numbers") from None
    if len(values) != len(SET_NAMES) or not all(math.isfinite(c) for c in values):
        raise ConfigError(
            f"{name} = {centers!r}; expected 5 finite numbers, for {', '.join(SET_NAMES)}"
        )
    gaps = np.diff(values)
    if np.any(gaps <= 0):
        raise ConfigError(f"{name} = {centers!r}; expected strictly increasing centres NL..PL")
    try:
        width = float(half_width)
    except (TypeError, ValueError):
        width = math.nan
    if not (math.isfinite(width) and width > 0):
        raise ConfigError(f"{half_name} = {half_width!r}; expected a finite number > 0")
    # Inputs need overlapping neighbours, else an error between two sets fires no rule at all.
    if cover and width <= gaps.max() / 2:
        raise ConfigError(
            f"{half_name} = {half_width!r} leaves gaps between the sets of {name} = {values}; "
            f"expected more than half the largest spacing ({gaps.max() / 2:g})"
        )
    return values


def _check_rules(rules) -> tuple[tuple[str, str, str, str], ...]:
    """Validate the rule table: every (trans set, rot set) pair exactly once, known labels."""
    try:
        table = tuple(tuple(str(label) for label in rule) for rule in rules)
    except TypeError:
        raise ConfigError(f"rules = {rules!r}; expected 25 4-tuples of set names") from None
    seen = set()
    for rule in table:
        if len(rule) != 4 or any(label not in SET_NAMES for label in rule):
            raise ConfigError(
                f"rules has entry {rule!r}; expected (trans_set, rot_set, out_trans_set, "
                f"out_rot_set) with each name one of {SET_NAMES}"
            )
        if rule[:2] in seen:
            raise ConfigError(f"rules has input pair {rule[:2]!r} twice; expected it once")
        seen.add(rule[:2])
    if len(seen) != len(SET_NAMES) ** 2:
        missing = [(t, r) for t in SET_NAMES for r in SET_NAMES if (t, r) not in seen]
        raise ConfigError(f"rules lacks input pairs {missing}; expected all 25 combinations")
    return table


@dataclass(frozen=True)
class FuzzyConfig:
    """Sets, rules and defuzzification of ``FuzzyController`` (defaults: see module docstring)."""

    # centres of e_trans's NL, NS, Z, PS, PL, cm (paper: {-2, -1, 0, 1, 2})
    trans_centers_cm: tuple[float, ...] = (-2.0, -1.0, 0.0, 1.0, 2.0)
    # half-width Δt of every e_trans triangle, cm (paper: 1.0)
    trans_half_width_cm: float = 1.0
    # centres of e_rot's NL..PL, deg (paper: {-60, -30, 0, 30, 60})
    rot_centers_deg: tuple[float, ...] = (-60.0, -30.0, 0.0, 30.0, 60.0)
    # half-width Δr of every e_rot triangle, deg (paper: 30)
    rot_half_width_deg: float = 30.0
    # centres of the translation command's NL..PL, mm (ours; positive = push forward)
    out_trans_centers_mm: tuple[float, ...] = (-5.0, -2.5, 0.0, 2.5, 5.0)
    # half-width of every translation command triangle, mm (ours)
    out_trans_half_width_mm: float = 2.5
    # centres of the rotation command's NL..PL, deg (ours; positive = rotate so that D grows)
    out_rot_centers_deg: tuple[float, ...] = (-30.0, -15.0, 0.0, 15.0, 30.0)
    # half-width of every rotation command triangle, deg (ours)
    out_rot_half_width_deg: float = 15.0
    # rule table: (trans_set, rot_set, out_trans_set, out_rot_set), all 25 input pairs once
    rules: tuple[tuple[str, str, str, str], ...] = DEFAULT_RULES
    # samples of each output universe for the centroid; more is closer to the exact centroid
    n_samples: int = 1001
    # "centroid" (Mamdani, eq. 8 + centroid, as scikit-fuzzy) or "weighted_mean" (eq. 9 printed)
    defuzzification: Literal["centroid", "weighted_mean"] = "centroid"

    def __post_init__(self):
        # object.__setattr__: normalise lists (e.g. from a JSON config) to tuples on a frozen class
        checks = (
            ("trans_centers_cm", "trans_half_width_cm", True),
            ("rot_centers_deg", "rot_half_width_deg", True),
            ("out_trans_centers_mm", "out_trans_half_width_mm", False),
            ("out_rot_centers_deg", "out_rot_half_width_deg", False),
        )
        for name, half_name, cover in checks:
            half = getattr(self, half_name)
            values = _check_sets(name, getattr(self, name), half_name, half, cover=cover)
            object.__setattr__(self, name, values)
            object.__setattr__(self, half_name, float(half))
        object.__setattr__(self, "rules", _check_rules(self.rules))
        if not isinstance(self.n_samples, int) or self.n_samples < 51:
            raise ConfigError(f"n_samples = {self.n_samples!r}; expected an integer >= 51")
        if self.defuzzification not in ("centroid", "weighted_mean"):
            raise ConfigError(
                f"defuzzification = {self.defuzzification!r}; "
                "expected 'centroid' or 'weighted_mean'"
            )


@dataclass(frozen=True)
class FuzzyResult:
    """One inference, everything a recorder needs. Batch shape ``S`` is that of the inputs.

    Crisp values are floats for scalar inputs, arrays of shape S otherwise. Set axes follow
    ``SET_NAMES`` (NL, NS, Z, PS, PL).
    """

    e_trans_cm: float | np.ndarray  # input as given (before saturation), cm
    e_rot_deg: float | np.ndarray  # input as given (before saturation), deg
    translation_mm: float | np.ndarray  # crisp translation command, mm
    rotation_deg: float | np.ndarray  # crisp rotation command, deg
    mu_trans: np.ndarray  # (*S, 5) membership of e_trans in each set
    mu_rot: np.ndarray  # (*S, 5) membership of e_rot in each set
    rule_activation: np.ndarray  # (*S, 5, 5) min of the two, [trans_set, rot_set] (eq. 7)
    out_trans_cut: np.ndarray  # (*S, 5) clip level of each translation output set (eq. 8)
    out_rot_cut: np.ndarray  # (*S, 5) clip level of each rotation output set (eq. 8)
    out_trans_universe_mm: np.ndarray  # (N,) sampled translation command universe, mm
    out_trans_membership: np.ndarray  # (*S, N) aggregated translation output membership
    out_rot_universe_deg: np.ndarray  # (N,) sampled rotation command universe, deg
    out_rot_membership: np.ndarray  # (*S, N) aggregated rotation output membership

    def to_dict(self) -> dict[str, float | list]:
        """Flat dict of plain Python floats and lists, keyed by field name, for recording.

        ``rule_activation`` is flattened row-major to 25 values: index ``5 * i + j`` is the
        rule (trans set i, rot set j).
        """
        out = {f.name: np.asarray(getattr(self, f.name)).tolist() for f in fields(self)}
        shape = np.shape(self.rule_activation)[:-2]
        out["rule_activation"] = np.reshape(self.rule_activation, (*shape, 25)).tolist()
        return out


def _finite_input(name: str, value, expected: str) -> np.ndarray:
    """``value`` as a float array, or a FuzzyInputError naming the input and the bad value."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FuzzyInputError(f"{name} = {value!r}; expected {expected}") from None
    finite = np.isfinite(array)
    if not finite.all():
        where = np.argwhere(~finite)[0]
        at = f" at index {tuple(where.tolist())}" if array.ndim else ""
        bad = array[tuple(where)] if array.ndim else array
        raise FuzzyInputError(
            f"{name} = {float(bad)}{at}; expected {expected} (check the pose estimate)"
        )
    return array


class FuzzyController:
    """Mamdani fuzzy controller of the paper (eq. 6-9), vectorised with numpy.

    Everything that does not depend on the inputs (output memberships on the sampled
    universes, rule-to-output-set masks, centroid weights) is computed here, once, so a call
    costs tens of µs. Both inputs, and both outputs, are handled as one stacked axis of
    length 2 (translation first), halving the number of numpy calls.
    """

    def __init__(self, config: FuzzyConfig | None = None):
        self.config = cfg = config if config is not None else FuzzyConfig()
        self._in_centers = np.array([cfg.trans_centers_cm, cfg.rot_centers_deg])  # (2, 5)
        self._in_half = np.array([[cfg.trans_half_width_cm], [cfg.rot_half_width_deg]])
        self._in_lo, self._in_hi = self._in_centers[:, 0], self._in_centers[:, -1]

        out_centers = np.array([cfg.out_trans_centers_mm, cfg.out_rot_centers_deg])  # (2, 5)
        out_half = np.array([[cfg.out_trans_half_width_mm], [cfg.out_rot_half_width_deg]])
        # The universes hold the outermost triangles whole, so a lone PL defuzzifies to its
        # centre rather than to the centroid of half a triangle.
        self._universes = np.linspace(
            out_centers[:, 0] - out_half[:, 0],
            out_centers[:, -1] + out_half[:, 0],
            cfg.n_samples,
            axis=-1,
        )  # (2, N)
        # Every result hands these out; read-only so no caller can corrupt later calls.
        self._universes.setflags(write=False)
        self._out_centers = out_centers
        self._out_mf = triangular_membership(
            self._universes, out_centers[:, None], out_half[:, None]
        )
        self._out_mf = np.ascontiguousarray(np.moveaxis(self._out_mf, -1, -2))  # (2, 5, N)
        self._area_w, self._moment_w = _centroid_weights(self._universes)

        # masks[i, j, v, k] = 1 where rule (trans set i, rot set j) names set k of output v
        index = {name: k for k, name in enumerate(SET_NAMES)}
        self._masks = np.zeros((5, 5, 2, 5))
        for t, r, out_t, out_r in cfg.rules:
            self._masks[index[t], index[r], 0, index[out_t]] = 1.0
            self._masks[index[t], index[r], 1, index[out_r]] = 1.0

    @property
    def out_trans_universe_mm(self) -> np.ndarray:
        """Sampled translation command universe (N,), mm."""
        return self._universes[0]

    @property
    def out_rot_universe_deg(self) -> np.ndarray:
        """Sampled rotation command universe (N,), deg."""
        return self._universes[1]

    def __call__(self, e_trans_cm, e_rot_deg) -> FuzzyResult:
        """Infer the commands for signed errors ``e_trans_cm`` (cm) and ``e_rot_deg`` (deg).

        Scalars or arrays that broadcast together (batch shape S). ``e_trans_cm`` > 0 means
        the target is ahead of the tip along the vessel. Errors beyond the outermost centres
        saturate (NL and PL are shoulders). NaN or infinite input raises FuzzyInputError.
        A batch holds (*S, 2, 5, N) floats at once, ~80 kB per input pair at N = 1001.
        """
        e_t = _finite_input("e_trans_cm", e_trans_cm, "a finite signed translation error, cm")
        e_r = _finite_input("e_rot_deg", e_rot_deg, "a finite signed rotation error, deg")
        e_t, e_r = np.broadcast_arrays(e_t, e_r)
        errors = np.stack([e_t, e_r], axis=-1)  # (*S, 2)

        # Saturate at the outermost centres, then fuzzify (eq. 6).
        saturated = np.minimum(np.maximum(errors, self._in_lo), self._in_hi)
        mu = triangular_membership(saturated, self._in_centers, self._in_half)  # (*S, 2, 5)
        mu_t, mu_r = mu[..., 0, :], mu[..., 1, :]
        # Rule activation: fuzzy AND as min (eq. 7), all 25 pairs at once.
        activation = np.minimum(mu_t[..., :, None], mu_r[..., None, :])  # (*S, 5, 5)
        # Clip level of each output set: max over the rules that name it (eq. 8).
        # activation >= 0, so multiplying by the 0/1 mask is the same as min with it.
        cut = (activation[..., None, None] * self._masks).max(axis=(-4, -3))  # (*S, 2, 5)
        # Aggregate the clipped output sets by max over the sampled universes.
        aggregated = np.minimum(cut[..., None], self._out_mf).max(axis=-2)  # (*S, 2, N)

        if self.config.defuzzification == "centroid":
            # == centroid(universe, aggregated), with the universe-only factors precomputed
            crisp = (aggregated * self._moment_w).sum(-1) / (aggregated * self._area_w).sum(-1)
        else:  # eq. 9 as printed: clip levels weight the set centres
            crisp = (cut * self._out_centers).sum(-1) / cut.sum(-1)

        scalar = e_t.ndim == 0
        return FuzzyResult(
            e_trans_cm=float(e_t) if scalar else e_t,
            e_rot_deg=float(e_r) if scalar else e_r,
            translation_mm=float(crisp[0]) if scalar else crisp[..., 0],
            rotation_deg=float(crisp[1]) if scalar else crisp[..., 1],
            mu_trans=mu_t,
            mu_rot=mu_r,
            rule_activation=activation,
            out_trans_cut=cut[..., 0, :],
            out_rot_cut=cut[..., 1, :],
            out_trans_universe_mm=self._universes[0],
            out_trans_membership=aggregated[..., 0, :],
            out_rot_universe_deg=self._universes[1],
            out_rot_membership=aggregated[..., 1, :],
        )


def _centroid_weights(universe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample weights (..., N) such that area = Σ w_a μ and moment = Σ w_m μ.

    Both are linear in the membership μ, so ``centroid`` splits into two dot products with
    weights that depend on the universe only (the trapezoid rule and its first moment).
    """
    x0, dx = universe[..., :-1], np.diff(universe, axis=-1)
    area_w = np.zeros_like(universe)
    moment_w = np.zeros_like(universe)
    # segment [x0, x0 + dx] contributes 0.5 dx (y1 + y2) to the area and
    # x0 * 0.5 dx (y1 + y2) + dx² (y1 + 2 y2) / 6 to the moment (see ``centroid``)
    area_w[..., :-1] += 0.5 * dx
    area_w[..., 1:] += 0.5 * dx
    moment_w[..., :-1] += 0.5 * x0 * dx + dx**2 / 6.0
    moment_w[..., 1:] += 0.5 * x0 * dx + dx**2 / 3.0
    return area_w, moment_w


def skfuzzy_simulation(controller: FuzzyController):
    """The controller's sets and rules built with scikit-fuzzy's control API, the reference
    the tests and ``benchmarks/bench_fuzzy.py`` compare against (needs the dev extra's
    scikit-fuzzy; imported here only)."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    cfg = controller.config
    # Input universes end at the outermost centres, so scikit-fuzzy saturates as cathlog does.
    trans = ctrl.Antecedent(np.linspace(-2.0, 2.0, 401), "e_trans")
    rot = ctrl.Antecedent(np.linspace(-60.0, 60.0, 481), "e_rot")
    out_trans = ctrl.Consequent(controller.out_trans_universe_mm, "translation")
    out_rot = ctrl.Consequent(controller.out_rot_universe_deg, "rotation")
    variables = (
        (trans, cfg.trans_centers_cm, cfg.trans_half_width_cm),
        (rot, cfg.rot_centers_deg, cfg.rot_half_width_deg),
        (out_trans, cfg.out_trans_centers_mm, cfg.out_trans_half_width_mm),
        (out_rot, cfg.out_rot_centers_deg, cfg.out_rot_half_width_deg),
    )
    for variable, centers, w in variables:
        for name, c in zip(SET_NAMES, centers, strict=True):
            variable[name] = fuzz.trimf(variable.universe, [c - w, c, c + w])
    rules = [
        ctrl.Rule(trans[t] & rot[r], (out_trans[out_t], out_rot[out_r]))
        for t, r, out_t, out_r in cfg.rules
    ]
    # Defaults (cache=True): it is faster than cache=False here, and every timed input pair is
    # new, so nothing is served from the cache.
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
