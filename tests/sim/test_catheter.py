import json
import math

import numpy as np
import pytest

from cathlog.errors import ConfigError
from cathlog.sim.catheter import CatheterConfig, CatheterSim
from cathlog.sim.phantom import parse_phantom

# straight parent along +x; a daughter leaving at x = 0, 40 degrees up (in the image plane)
T_PHANTOM = {
    "format": "cathlog.phantom/1",
    "name": "t",
    "units": "mm",
    "camera": {"width_px": 96, "height_px": 72, "mm_per_px": 1.2, "center_mm": [0.0, 0.0]},
    "vessels": [
        {"id": "main", "parent": None, "centerline": [[-40.0, 0, 0], [40.0, 0, 0]], "radius": 6.0},
        {
            "id": "side",
            "parent": "main",
            "centerline": [[0.0, 0, 0], [30 * math.cos(0.7), 30 * math.sin(0.7), 0]],
            "radius": 4.0,
        },
    ],
    "entry": {"vessel": "main"},
    "target": {"vessel": "side", "arc_mm": 20.0, "tolerance_mm": 3.0},
}
EXACT = dict(slip_noise=0.0, slip_factor=1.0, backlash_deg=0.0, rotation_lag=1.0, branch_noise=0.0)


def _sim(**overrides):
    phantom = parse_phantom(json.dumps(T_PHANTOM), "t.json")
    return CatheterSim(phantom, CatheterConfig(**{**EXACT, **overrides}))


def _offset(sim):
    p = sim.pose()
    rel = (p.tip - p.bend_point)[:2]
    t = p.shaft_tangent[:2] / np.linalg.norm(p.shaft_tangent[:2])
    return float(t[0] * rel[1] - t[1] * rel[0])


def test_push_moves_the_tip_along_the_centerline():
    sim = _sim()
    rng = np.random.default_rng(0)
    sim.reset(math.pi / 2)  # bend towards the camera: no in-plane offset, stays in "main"
    before = sim.pose()
    sim.translate(10.0, rng)
    after = sim.pose()
    assert sim.state.depth == pytest.approx(15.0 + 10.0)
    assert after.tip[0] - before.tip[0] == pytest.approx(10.0, abs=0.3)
    assert after.bend_point[1] == pytest.approx(0.0, abs=1e-6)  # the shaft is on the centerline
    assert sim.tip_vessel == "main"


def test_rotating_180_degrees_mirrors_the_bend_offset():
    sim = _sim()
    sim.reset(0.3)
    d0 = _offset(sim)
    sim.rotate(math.pi)
    assert _offset(sim) == pytest.approx(-d0, abs=1e-6)
    assert abs(d0) == pytest.approx(sim.config.max_offset_mm * math.cos(0.3), rel=1e-3)


def test_projection_follows_d_prime():
    sim = _sim()
    d_max = sim.config.max_offset_mm
    for theta in np.linspace(-math.pi, math.pi, 13):
        sim.reset(float(theta))
        assert _offset(sim) == pytest.approx(d_max * math.cos(theta), abs=1e-6)


@pytest.mark.parametrize(("theta", "expected"), [(0.0, "side"), (math.pi, "main")])
def test_aligned_tip_enters_the_daughter_anti_aligned_stays(theta, expected):
    sim = _sim()
    rng = np.random.default_rng(0)
    sim.reset(theta)  # θ = 0: bend to the left of travel (+y), towards the daughter
    sim.translate(60.0, rng)  # from the entry (x = -25) well past the junction
    assert sim.tip_vessel == expected
    assert sim.state.events and sim.state.events[0].endswith(expected)


def test_retraction_retraces_the_path():
    sim = _sim()
    rng = np.random.default_rng(0)
    sim.reset(0.0)
    sim.translate(20.0, rng)
    tip_before = sim.pose().tip.copy()
    sim.translate(20.0, rng)
    assert sim.tip_vessel == "side"
    sim.translate(-20.0, rng)
    assert sim.tip_vessel == "main"
    assert len(sim.state.segments) == 1
    np.testing.assert_allclose(sim.pose().tip, tip_before, atol=0.3)
    sim.translate(-500.0, rng)  # cannot pull the bend out of the vessel
    assert sim.state.depth == pytest.approx(sim.config.bend_length_mm)


def test_backlash_dead_band_and_lag():
    sim = _sim(backlash_deg=10.0, rotation_lag=0.5)
    sim.reset(0.0)
    sim.rotate(math.radians(4.0))  # inside the dead band: the tip does not turn
    assert sim.state.tip_angle == pytest.approx(0.0)
    sim.rotate(math.radians(16.0))  # base at 20 deg, goal 15 deg, half of it this action
    assert math.degrees(sim.state.tip_angle) == pytest.approx(7.5)
    assert sim.preview_rotation(0.0)[1] == pytest.approx(math.radians(11.25))


def test_slip_loses_part_of_the_push():
    sim = _sim(slip_factor=0.8)
    sim.reset(math.pi / 2)
    moved = sim.translate(10.0, np.random.default_rng(0))
    assert moved == pytest.approx(8.0)
    assert sim.state.pushed_total == pytest.approx(10.0)


def test_wall_contact_limits_the_bend_and_reports_a_force():
    narrow = _sim(bend_angle_deg=60.0)  # free offset ~ 5.7 mm, in a 4 mm daughter
    rng = np.random.default_rng(0)
    narrow.reset(0.0)
    narrow.translate(55.0, rng)
    assert narrow.tip_vessel == "side"
    pose = narrow.pose()
    assert pose.contact_force > 0
    assert pose.bend_angle < math.radians(60.0)
    side = narrow.phantom.vessels["side"]
    off = pose.tip - side.point(narrow.tip_arc)
    off -= (off @ side.tangent(narrow.tip_arc)) * side.tangent(narrow.tip_arc)
    assert np.linalg.norm(off) <= side.radius(narrow.tip_arc) - narrow.config.diameter_mm / 2 + 0.1


def test_pushing_into_a_dead_end_blocks():
    sim = _sim()
    sim.reset(math.pi)
    sim.translate(200.0, np.random.default_rng(0))
    assert sim.tip_vessel == "main"
    assert sim.tip_arc == pytest.approx(sim.phantom.vessels["main"].length)
    assert sim.state.blocked_mm > 0 and sim.pose().contact_force > 0


def test_bad_config_is_refused():
    with pytest.raises(ConfigError, match="bend_angle_deg"):
        CatheterConfig(bend_angle_deg=0.0)
    with pytest.raises(ConfigError, match="initial_depth_mm"):
        CatheterConfig(initial_depth_mm=5.0)
