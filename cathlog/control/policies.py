"""Scripted policies: the "follow the path" heuristic and a uniform random baseline.

Both act in the env's normalised action space ([translation, rotation] in [-1, 1]) and share
one small interface (``reset()`` at the start of an episode, ``act(obs) -> action``), which is
what ``cathlog sim`` and ``cathlog record`` drive.

The heuristic is privileged: it reads the simulator's state (the route, the tip's vessel and
arc, the bend orientation) and plans with the simulator's own tip model. It shows that the task
is solvable within the step budget, and that it is not trivial (it still fails sometimes: slip,
backlash and the junction noise are not in its plan).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from cathlog import constants as K
from cathlog.errors import ConfigError
from cathlog.sim.env import BifurcationNavEnv

DECISION_MARGIN = 0.12  # plan a push across a junction only with this much agreement to spare
ANGLE_TOLERANCE_DEG = 12.0  # close enough to the planned bend orientation to push through
CLEARANCE_MM = 3.0  # stop this far before a junction while the bend is still turning
_THETAS = np.radians(np.arange(-180.0, 180.0, 5.0))


class Policy(Protocol):
    def reset(self) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class RandomPolicy:
    """Uniform actions in [-1, 1]², from its own seeded generator."""

    def __init__(self, seed: int | None = None):
        self._rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class HeuristicPolicy:
    """Rotate the bend towards the next branch on the route (or away from a wrong one), then push.

    In a wrong vessel it pulls back to the junction; in the target vessel it pushes the remaining
    arc length (pulls it back from beyond the target's window). ``env`` must be (or wrap) a
    :class:`BifurcationNavEnv`.
    """

    def __init__(self, env):
        self.env: BifurcationNavEnv = env.unwrapped

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        env = self.env
        sim, phantom = env.sim, env.phantom
        c = env.config
        slip = sim.config.slip_factor
        vessel, arc = sim.tip_vessel, sim.tip_arc
        route = phantom.route()
        if vessel not in route:
            back = (arc + CLEARANCE_MM) / slip
            return _action(-back / c.max_translation_mm, 0.0)
        exit_arc = route_exit_mm(env)
        if exit_arc is not None and arc > exit_arc:  # went past where the route leaves
            back = (arc - exit_arc + CLEARANCE_MM) / slip
            return _action(-back / c.max_translation_mm, 0.0)
        target = phantom.target
        if vessel == target.vessel and arc > target.arc_mm + target.tolerance_mm:
            # past the target's window (a push of someone else's carried it there): back to it
            return _action(-(arc - target.arc_mm) / slip / c.max_translation_mm, 0.0)
        if vessel == target.vessel and not self._junctions_ahead(vessel, arc, target.arc_mm):
            push = gentle_push(env, target.arc_mm - arc) / slip
            return _action(push / c.max_translation_mm, 0.0)
        reach = arc + c.max_translation_mm * slip
        decisions = self._junctions_ahead(vessel, arc, reach)
        if not decisions:
            return _action(1.0, 0.0)
        theta, planned = self._plan(decisions)
        rotation = self._rotation_towards(theta)
        after = self._tip_angle_after(rotation)
        aligned = abs(_wrap(after - theta)) < math.radians(ANGLE_TOLERANCE_DEG)
        if aligned:
            # push through every junction the plan covers, stop short of the next one
            stop = decisions[planned][0] - CLEARANCE_MM if planned < len(decisions) else reach
            if planned == len(decisions) and vessel == target.vessel:
                stop = min(stop, target.arc_mm)
            push = gentle_push(env, stop - arc, [b for b, enter in decisions[:planned] if enter])
            push /= slip
            if planned < len(decisions) and stop <= arc:
                push = 0.0
        else:
            push = max(0.0, decisions[0][0] - CLEARANCE_MM - arc) / slip
        rot_action = math.degrees(rotation) / c.max_rotation_deg
        return _action(push / c.max_translation_mm, rot_action)

    # --- planning (shared with the scripted expert: see ``plan_bend``) ------------------------

    def _junctions_ahead(
        self, vessel: str, arc: float, until: float
    ) -> list[tuple[float, str | None]]:
        return junctions_ahead(self.env, vessel, arc, until)

    def _margin(self, b: float, enter: str | None, theta: float) -> float:
        return junction_margin(self.env, b, enter, theta)

    def _plan(self, decisions: list[tuple[float, str | None]]) -> tuple[float, int]:
        return plan_bend(self.env, decisions)

    def _rotation_towards(self, theta: float) -> float:
        """Base rotation (rad, within the action's range) that brings the tip towards θ, taking
        up the backlash's dead band on the way."""
        sim = self.env.sim
        c = self.env.config
        error = _wrap(theta - sim.state.tip_angle)
        if abs(error) < math.radians(2.0):
            return 0.0
        play = math.radians(sim.config.backlash_deg) / 2.0
        goal_base = (
            sim.state.tip_angle + error / sim.config.rotation_lag + math.copysign(play, error)
        )
        limit = math.radians(c.max_rotation_deg)
        return float(np.clip(goal_base - sim.state.base_angle, -limit, limit))

    def _tip_angle_after(self, rotation: float) -> float:
        """The tip angle after a base rotation, from the simulator's own backlash model."""
        return self.env.sim.preview_rotation(rotation)[1]


# --- junction planning with the simulator's own tip model ------------------------------------
# Used by HeuristicPolicy and by the scripted oracle expert (cathlog.control.expert), which
# both need "the bend orientation θ that enters the route's daughter at this junction".


def route_exit_mm(env) -> float | None:
    """The branch arc (mm on the tip's vessel) where the route to the target leaves it; None
    in the target vessel or off the route. ``env``: a BifurcationNavEnv."""
    phantom, vessel = env.phantom, env.sim.tip_vessel
    route = phantom.route()
    if vessel not in route or vessel == route[-1]:
        return None
    return phantom.vessels[route[route.index(vessel) + 1]].branch_arc


def gentle_push(env, push_mm: float, entering: Sequence[float] = ()) -> float:
    """``push_mm`` (mm, of the tip's advance), shortened so that a tip caught in a steep
    ostium is not pushed out of it (see :mod:`cathlog.sim.catheter`): while the tip is held
    by an ostium, at most 90 % of the catheter's gentle push; and a push that crosses one of
    the branch arcs ``entering`` (mm on the tip's vessel) into a steep ostium stops half a
    gentle push beyond it."""
    sim = env.sim
    gentle = sim.config.ostium_gentle_push_mm
    push = max(0.0, push_mm)
    if sim.engaged_mm() is not None:
        return min(push, 0.9 * gentle)
    for b in entering:
        children = [ch for bb, ch in env.phantom.branches.get(sim.tip_vessel, ()) if bb == b]
        if any(ch in sim.ostia for ch in children) and sim.tip_arc < b:
            return min(push, b - sim.tip_arc + 0.5 * gentle)
    return push


def junctions_ahead(env, vessel: str, arc: float, until: float) -> list[tuple[float, str | None]]:
    """[(branch arc mm, child to enter or None to stay)] for the junctions of ``vessel`` in
    (``arc``, ``until``] mm, for the route to the target. ``env``: a BifurcationNavEnv."""
    phantom = env.phantom
    route = phantom.route()
    nxt = route[route.index(vessel) + 1] if vessel != route[-1] else None
    out: list[tuple[float, str | None]] = []
    for b, child in phantom.branches.get(vessel, ()):
        if arc < b <= until and not any(abs(b - o[0]) < 1e-9 for o in out):
            at_b = [ch for bb, ch in phantom.branches[vessel] if bb == b]
            out.append((b, nxt if nxt in at_b else None))
        if nxt is not None and child == nxt and b > arc:
            break  # the route leaves this vessel here
    return out


def junction_margin(env, b: float, enter: str | None, theta: float) -> float:
    """How much the desired way at junction ``b`` (mm of the tip's vessel) beats the best other
    way (cosine units), for bend orientation θ (rad) with the tip pushed to the junction: the
    simulator's own rule without its noise (:meth:`~cathlog.sim.catheter.CatheterSim.
    way_margins`, which also knows steep ostia)."""
    return env.sim.way_margins(b, theta).get(enter, -4.0)


def plan_bend(
    env,
    decisions: list[tuple[float, str | None]],
    margin: Callable[[float, str | None, float], float] | None = None,
    thetas: np.ndarray = _THETAS,
) -> tuple[float, int]:
    """The bend orientation θ (rad) that wins the most consecutive junctions of ``decisions``
    (and by how many), trying ``thetas`` (rad). ``margin(b, enter, θ)`` scores a junction
    (default :func:`junction_margin`); a plan covers ``count`` junctions when its worst margin
    reaches ``DECISION_MARGIN``, else the best single-junction plan is returned."""
    if margin is None:

        def margin(b: float, enter: str | None, theta: float) -> float:
            return junction_margin(env, b, enter, theta)

    best_theta, best_count, best_score = 0.0, -1, -math.inf
    for count in range(len(decisions), 0, -1):
        for theta in thetas:
            score = min(margin(b, enter, theta) for b, enter in decisions[:count])
            if score > best_score:
                best_theta, best_score = float(theta), score
        if best_score >= DECISION_MARGIN or count == 1:
            best_count = count
            break
        best_score = -math.inf
    return best_theta, best_count


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _action(translation: float, rotation: float) -> np.ndarray:
    return np.clip(np.array([translation, rotation], dtype=np.float32), -1.0, 1.0)


# --- the route heuristic: the route observation's fields alone --------------------------------

ROUTE_PAST_MM = 8.0  # push this far beyond a junction's ostium to cross it
ROUTE_ALIGNED_DEG = 25.0  # the bend this near its goal orientation: push through the junction
ROUTE_SAME_WAY_DEG = 10.0  # two ways out this close in the image differ out of its plane
ROUTE_RETRY_LEAN_DEG = (0.0, 35.0, -35.0, 60.0, -60.0)  # the bend's lean, try after try, deg
ROUTE_MIN_LEAN = math.radians(12.0)  # bend_side != 0: at least this far off the plane, rad
ROUTE_IN_PLANE = 0.9  # |D| at least this share of its amplitude: the bend is in the plane
ROUTE_PROBE_DEG = 30.0  # the turn that lets bend_side's estimate see the side, deg


class RouteHeuristicPolicy:
    """Steer from the route observation alone (``EnvConfig.observation = "route"``): what a
    policy can learn from those fields, with no simulator state.

    At the next junction on the route the bend must favour the route's way out over the other
    way nearest it (``route_turn_*`` against ``route_other_*``): fully to the left of the shaft
    (D > 0, θ = 0) when the route lies left of that other way, fully right (θ = π) otherwise,
    the mirror-safe poses (a bend in the image plane shows the largest |D|, and its mirror is
    itself). The bend's current angle is |θ| = acos(D / A) (A: the largest |D| seen lately,
    decaying by 0.8 a step) on the side ``bend_side`` says (0: in the image plane, done when
    D has the wanted sign and most of A); the base turns by the angle left over the tip's
    lag, plus half the backlash. Aligned, it pushes through the junction; else up to it. Off
    the route it pulls back as far as ``route_off`` says; past the last junction it pushes the
    ``route_remaining`` distance, in gentle pushes just after a junction (a caught ostium).
    Just after an aimed push through a junction, a tip less than a bend length off the route
    gets one more gentle push before it is pulled back (a tip that entered its daughter shows
    beside it in the image until its bend is in).
    A daughter tilted out of the image plane may miss an in-plane bend: after each wrong entry
    (``route_off`` rising from 0) the next try leans the bend out of the plane, towards then
    away from the camera (ROUTE_RETRY_LEAN_DEG, by ``bend_side``). Where the route's way and
    the other look the same in the image (one leaves towards or away from the camera), it
    leans the bend ±90°, alternating. The count of wrong entries and the amplitude are all it
    remembers: a policy without memory would need them in its fields.

    It reads the env's configuration (the action scales, the camera's mm per px, the
    catheter's calibration: slip, lag, backlash, gentle push), never its state.
    """

    def __init__(self, env):
        env = env.unwrapped
        if env.config.observation != K.OBS_ROUTE:
            raise ConfigError(
                f"--policy route-heuristic acts on the route observation, but the env's is "
                f"{env.config.observation!r}; set observation = 'route' (--observation route)"
            )
        self._index = {name: i for i, name in enumerate(K.ROUTE_OBS_NAMES)}
        c, cat = env.config, env.config.catheter
        self._mm_per_px = env.camera.spec.mm_per_px
        self._max_t, self._max_r = c.max_translation_mm, c.max_rotation_deg
        self._slip, self._lag = cat.slip_factor, cat.rotation_lag
        self._play_deg, self._gentle = cat.backlash_deg, cat.ostium_gentle_push_mm
        self._hold, self._bend_mm = cat.ostium_hold_mm, cat.bend_length_mm
        self.reset()

    def reset(self) -> None:
        self._amplitude = 0.3  # largest |D| seen, in the bend_offset field's units
        self._last_junction: float | None = None
        self._since_junction_mm = math.inf
        self._wrong_entries, self._off = 0, False  # entries into a wrong way so far
        self._turned = 0.0  # the way the base last turned (+1, -1; 0 not yet)
        self._confirming = False  # the last push was the gentle look after a junction

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = {name: float(obs[i]) for name, i in self._index.items()}
        scale_mm = 400.0 * self._mm_per_px  # the route distances' unit (400 px), mm
        d = o["bend_offset"]
        # the bend's amplitude here: the largest |D| lately (walls squash it where it narrows)
        self._amplitude = max(abs(d), 0.9 * self._amplitude, 0.2)
        junction = o["route_junction"]
        if self._last_junction is not None and junction > self._last_junction + 0.05:
            self._since_junction_mm = 0.0  # the junction was passed (the next is farther)
        self._last_junction = junction
        confirming, self._confirming = self._confirming, False
        if o["route_off"] > 0.0:
            if not self._off:  # a new excursion off the route: a wrong entry, or not yet in
                self._off = True
                self._wrong_entries += 1
                near = o["route_off"] * scale_mm < self._bend_mm
                if near and self._since_junction_mm < self._bend_mm:
                    # a junction just passed and at most a bend length off: a tip that entered
                    # its daughter shows beside it until its bend is in; push once, gently
                    self._confirming = True
                    self._since_junction_mm = math.inf
                    return _action(0.9 * self._gentle / self._slip / self._max_t, 0.0)
            back = (o["route_off"] * scale_mm + CLEARANCE_MM) / self._slip
            return _action(-back / self._max_t, 0.0)
        if confirming:  # it was in the daughter after all
            self._wrong_entries -= 1
        self._off = False
        rotation_deg, aligned = self._turn(o, d)
        if junction >= 1.0:  # past the last junction: push what is left of the route
            push = o["route_remaining"] * scale_mm
            if self._since_junction_mm < self._hold:
                push = min(push, 0.9 * self._gentle)
        else:
            ahead = junction * scale_mm
            push = ahead + ROUTE_PAST_MM if aligned else max(0.0, ahead - CLEARANCE_MM)
        self._since_junction_mm += push
        return _action(push / self._slip / self._max_t, rotation_deg / self._max_r)

    def _turn(self, o: dict[str, float], d: float) -> tuple[float, bool]:
        """(base rotation, deg; whether the bend is at its goal) for the next junction."""
        if o["route_junction"] >= 1.0:
            return 0.0, True
        route = math.atan2(o["route_turn_sin"], o["route_turn_cos"])
        if o["bend_side"] == 0.0 and abs(d) < ROUTE_IN_PLANE * self._amplitude:
            # no side, yet the bend is out of the plane: the side is unknown (the estimate needs
            # the bend turned): turn it a little and look again
            return self._base(math.radians(ROUTE_PROBE_DEG)), False
        if o["bend_side"] == 0.0:  # in the image plane: D's sign tells which way it leans
            theta = 0.0 if d >= 0.0 else math.pi
        else:
            # off the plane by more than bend_side's dead zone, whatever D / A says
            angle = max(math.acos(max(-1.0, min(1.0, d / self._amplitude))), ROUTE_MIN_LEAN)
            theta = o["bend_side"] * min(angle, math.pi - ROUTE_MIN_LEAN)
        tries = self._wrong_entries
        if o["route_other_cos"] == 0.0 and o["route_other_sin"] == 0.0:
            want = 1.0 if o["route_turn_sin"] >= 0.0 else -1.0  # no other way seen
        else:
            other = math.atan2(o["route_other_sin"], o["route_other_cos"])
            if abs(math.degrees(_wrap(route - other))) < ROUTE_SAME_WAY_DEG:
                # the two ways look the same in the image: one leaves out of its plane. Lean
                # the bend towards the camera, then, after each wrong entry, away and back
                goal = math.pi / 2 * (1.0 if tries % 2 == 0 else -1.0)
                error = _wrap(goal - theta)
                return self._base(error), abs(math.degrees(error)) < ROUTE_ALIGNED_DEG
            want = 1.0 if _wrap(route - other) >= 0.0 else -1.0
        # in the plane first; after each wrong entry, leaning more towards or away from the
        # camera (a daughter tilted out of the plane: its ostium misses an in-plane bend)
        lean = math.radians(ROUTE_RETRY_LEAN_DEG[tries % len(ROUTE_RETRY_LEAN_DEG)])
        if lean == 0.0 and o["bend_side"] == 0.0 and want * d >= 0.6 * self._amplitude:
            return 0.0, True  # in the image plane (or near it), on the wanted side
        goal = lean if want > 0 else math.pi - lean
        error = _wrap(goal - theta)
        return self._base(error), abs(math.degrees(error)) < ROUTE_ALIGNED_DEG

    def _base(self, error_rad: float) -> float:
        """The base rotation (deg) that turns the tip by ``error_rad``: over the lag, plus the
        backlash taken up on the way (all of it turning back, none turning on the same way,
        half while the last turn's way is unknown)."""
        if abs(math.degrees(error_rad)) < 5.0:
            return 0.0
        sign = math.copysign(1.0, error_rad)
        play = self._play_deg * (
            0.5 if self._turned == 0 else (0.0 if sign == self._turned else 1.0)
        )
        self._turned = sign
        return math.degrees(error_rad) / self._lag + sign * play
