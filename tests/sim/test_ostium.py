"""Steep side branches: the bent tip catches the ostium, is carried in, and can slip out."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterConfig, CatheterSim
from cathlog.sim.phantom import parse_phantom

THETAS = np.radians(np.arange(-180.0, 180.0, 5.0))


def _branch(takeoff_deg: float, tilt_deg: float, side: float = -1.0) -> list[float]:
    """Unit direction of a branch leaving a +y parent at ``takeoff_deg``, to the left
    (``side`` -1) or right (+1), tilted ``tilt_deg`` out of the image plane (+: towards the
    camera)."""
    b, t = math.radians(takeoff_deg), math.radians(tilt_deg)
    return [side * math.sin(b) * math.cos(t), math.cos(b), math.sin(b) * math.sin(t)]


def steep_phantom(takeoff_deg: float, tilt_deg: float = 0.0, decoy: bool = False) -> str:
    """A straight aorta-sized parent up the image, one branch at (0, 0) and optionally a
    steep decoy 5 mm below it on the other side, tilted towards the camera."""
    vessels = [
        {"id": "main", "parent": None, "centerline": [[0, -45, 0], [0, 40, 0]], "radius": 6.5},
        {
            "id": "branch",
            "parent": "main",
            "centerline": [[0, 0, 0], [30 * v for v in _branch(takeoff_deg, tilt_deg)]],
            "radius": 3.5,
        },
    ]
    if decoy:
        end = [30 * v for v in _branch(80.0, 30.0, side=1.0)]
        vessels.append(
            {
                "id": "decoy",
                "parent": "main",
                "centerline": [[0, -5, 0], [end[0], end[1] - 5, end[2]]],
                "radius": 3.3,
            }
        )
    doc = {
        "format": "cathlog.phantom/1",
        "name": f"steep{takeoff_deg:.0f}",
        "camera": {"width_px": 96, "height_px": 72, "mm_per_px": 1.2, "center_mm": [0, 0]},
        "vessels": vessels,
        "entry": {"vessel": "main"},
        "target": {"vessel": "branch", "arc_mm": 20.0, "tolerance_mm": 4.0},
    }
    return json.dumps(doc)


def _sim(text: str, **overrides) -> CatheterSim:
    return CatheterSim(parse_phantom(text, "steep.json"), CatheterConfig(**overrides))


def _approach(sim: CatheterSim, theta: float, before_mm: float = 4.0) -> float:
    """Reset with the bend at θ and put the tip ``before_mm`` before the branch; its arc."""
    sim.reset(theta)
    b = sim.phantom.vessels["branch"].branch_arc
    sim.state.depth += b - before_mm - sim.tip_arc
    sim._pose = None
    return b


def _best_theta(sim: CatheterSim, way: str) -> float:
    sim.reset(0.0)  # the tip in the parent, before the branch
    b = sim.phantom.vessels[way].branch_arc
    return float(max(THETAS, key=lambda th: sim.way_margins(b, th).get(way, -9.0)))


def _enter(sim: CatheterSim, theta: float, seed: int, pushes=(6.0, 5.0, 5.0, 5.0)) -> str:
    rng = np.random.default_rng(seed)
    _approach(sim, theta)
    for push in pushes:  # gentle pushes, 5 mm of advance each, as an operator would
        sim.translate(push / sim.config.slip_factor, rng)
    return sim.tip_vessel


@pytest.mark.parametrize("takeoff", [75.0, 90.0])
def test_the_direction_rule_alone_cannot_enter_a_steep_branch(takeoff):
    sim = _sim(steep_phantom(takeoff), ostium_takeoff_deg=179.0)  # catching switched off
    b = sim.phantom.vessels["branch"].branch_arc
    assert max(sim.way_margins(b, th)["branch"] for th in THETAS) < 0.0


@pytest.mark.parametrize("tilt", [0.0, 35.0, -35.0])
@pytest.mark.parametrize("takeoff", [60.0, 75.0, 90.0])
def test_a_steep_branch_is_entered_by_catching_its_ostium(takeoff, tilt):
    text = steep_phantom(takeoff, tilt)
    sim = _sim(text)
    assert "branch" in sim.ostia and sim.ostia["branch"].takeoff_deg == pytest.approx(takeoff, 1)
    theta = _best_theta(sim, "branch")
    entered = [_enter(sim, theta, seed) for seed in range(40)]
    assert entered.count("branch") >= 38  # the margin is ~0.2, the catch noise 0.03
    # the bend turned the other way never catches it: the tip goes on up the parent
    away = [_enter(sim, theta + math.pi, seed) for seed in range(20)]
    assert away.count("main") == 20


def test_a_caught_tip_is_inside_the_branch_and_pointing_into_it():
    sim = _sim(steep_phantom(80.0))
    theta = _best_theta(sim, "branch")
    rng = np.random.default_rng(0)
    _approach(sim, theta, before_mm=1.0)
    sim.translate(3.0 / sim.config.slip_factor, rng)
    assert sim.tip_vessel == "branch" and sim.engaged_mm() is not None
    branch = sim.phantom.vessels["branch"]
    pose = sim.pose()
    centre = branch.point(sim.tip_arc)
    assert np.linalg.norm(pose.tip - centre) <= branch.radius(sim.tip_arc)
    assert float(pose.direction @ branch.direction(0.0)) > math.cos(math.radians(40.0))
    # the drawn catheter is one connected curve (no gap at the ostium's corner)
    steps = np.linalg.norm(np.diff(sim.shaft_points(), axis=0), axis=1)
    assert steps.max() < 3.0
    # pushed on, the whole bend goes in and the tip is no longer held by its tip alone
    for _ in range(4):
        sim.translate(4.0 / sim.config.slip_factor, rng)
    assert sim.tip_vessel == "branch" and sim.engaged_mm() is None


def test_turning_the_bend_away_pulls_the_tip_out():
    sim = _sim(steep_phantom(80.0), backlash_deg=0.0, rotation_lag=1.0)
    theta = _best_theta(sim, "branch")
    rng = np.random.default_rng(1)
    _approach(sim, theta, before_mm=1.0)
    sim.translate(3.0 / sim.config.slip_factor, rng)
    assert sim.tip_vessel == "branch"
    sim.rotate(math.radians(15.0))  # within the ostium's width: still held
    assert sim.tip_vessel == "branch"
    sim.rotate(math.radians(150.0))  # pointing away from the opening
    assert sim.tip_vessel == "main" and sim.state.slips == 1
    assert sim.state.events[-1].endswith("->main")


def test_a_hard_push_dislodges_a_caught_tip_a_gentle_one_does_not():
    sim = _sim(steep_phantom(80.0), slip_noise=0.0)
    theta = _best_theta(sim, "branch")

    def slipped(push_mm: float, seed: int) -> bool:
        rng = np.random.default_rng(seed)
        _approach(sim, theta, before_mm=1.0)
        sim.translate(2.0 / sim.config.slip_factor, rng)
        assert sim.tip_vessel == "branch"
        sim.translate(push_mm / sim.config.slip_factor, rng)
        return sim.tip_vessel == "main"

    gentle = sim.config.ostium_gentle_push_mm
    assert not any(slipped(gentle - 0.5, seed) for seed in range(30))
    hard = sum(slipped(15.0, seed) for seed in range(60))
    expected = 1 - math.exp(-(15.0 - gentle) / sim.config.ostium_slip_scale_mm)
    assert abs(hard / 60 - expected) < 0.2  # about 78 %


def test_a_steep_branch_beside_a_nearby_decoy():
    sim = _sim(steep_phantom(80.0, decoy=True))
    assert set(sim.ostia) == {"branch", "decoy"}
    theta = _best_theta(sim, "branch")
    entered = [_enter(sim, theta, seed, pushes=(3.0, 3.0, 3.0, 5.0, 5.0)) for seed in range(40)]
    assert entered.count("branch") >= 38 and "decoy" not in entered
    # and the decoy, 5 mm before it, can be entered on purpose
    theta_decoy = _best_theta(sim, "decoy")
    sim.reset(theta_decoy)
    b = sim.phantom.vessels["decoy"].branch_arc
    assert sim.way_margins(b, theta_decoy)["decoy"] > 0.1


def test_shallow_junctions_behave_and_draw_as_before():
    """Catching applies only above the takeoff angle: on the renal phantom (all branches below
    it) the whole random walk is the same with catching switched off."""
    phantom = load_phantom("renal")
    runs = []
    for takeoff in (55.0, 179.0):
        sim = CatheterSim(phantom, CatheterConfig(ostium_takeoff_deg=takeoff))
        assert not sim.ostia
        rng = np.random.default_rng(7)
        trace = []
        for _ in range(5):
            sim.reset(float(rng.uniform(-math.pi, math.pi)))
            for _ in range(12):
                sim.act(float(rng.uniform(-4, 15)), float(rng.uniform(-90, 90)), rng)
                trace.append((sim.tip_vessel, round(sim.tip_arc, 9)))
        runs.append((trace, rng.random()))
    assert runs[0] == runs[1]


def test_steep_entry_is_reproducible():
    sim = _sim(steep_phantom(75.0, 20.0))

    def walk(seed: int) -> list[str]:
        rng = np.random.default_rng(seed)
        sim.reset(0.3)
        events = []
        for _ in range(15):
            sim.state.events = []
            sim.act(float(rng.uniform(-3, 12)), float(rng.uniform(-60, 60)), rng)
            events += sim.state.events
        return events

    assert walk(3) == walk(3)


def test_the_encoder_counts_the_base_not_the_tip():
    sim = _sim(steep_phantom(80.0), backlash_deg=8.0, encoder_counts_per_rev=3600)
    sim.reset(1.0)
    assert sim.encoder_count() == 0
    sim.rotate(math.radians(3.0))  # inside the dead band: the tip does not move
    assert sim.state.tip_angle == pytest.approx(1.0)
    assert sim.encoder_count() == 30  # 3 deg at 10 counts per deg
    sim.rotate(math.radians(-10.0))
    assert sim.encoder_count() == -70


def test_bad_ostium_config_is_refused():
    from cathlog.errors import ConfigError

    with pytest.raises(ConfigError, match="ostium_takeoff_deg"):
        CatheterConfig(ostium_takeoff_deg=0.0)
    with pytest.raises(ConfigError, match="ostium_slip_scale_mm"):
        CatheterConfig(ostium_slip_scale_mm=0.0)
    with pytest.raises(ConfigError, match="encoder_counts_per_rev"):
        CatheterConfig(encoder_counts_per_rev=0)
