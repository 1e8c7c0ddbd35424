"""The paper's fuzzy controller: known answers, invariants, and agreement with scikit-fuzzy."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest

from cathlog.control import (
    DEFAULT_RULES,
    SET_NAMES,
    FuzzyConfig,
    FuzzyController,
    FuzzyInputError,
    FuzzyResult,
    bend_px_to_deg,
    centroid,
    px_to_cm,
)
from cathlog.control.fuzzy import skfuzzy_simulation
from cathlog.errors import CathlogError, ConfigError

NL, NS, Z, PS, PL = range(5)


@pytest.fixture(scope="module")
def controller() -> FuzzyController:
    return FuzzyController()


def test_memberships_known_answers(controller):
    result = controller(0.5, -45.0)
    np.testing.assert_allclose(result.mu_trans, [0, 0, 0.5, 0.5, 0])
    np.testing.assert_allclose(result.mu_rot, [0.5, 0.5, 0, 0, 0])
    result = controller(-1.75, 10.0)
    np.testing.assert_allclose(result.mu_trans, [0.75, 0.25, 0, 0, 0])
    np.testing.assert_allclose(result.mu_rot, [0, 0, 2 / 3, 1 / 3, 0])


def test_rule_activation_is_min_of_memberships(controller):
    result = controller(0.5, -45.0)
    act = result.rule_activation
    assert act.shape == (5, 5)
    np.testing.assert_allclose(act, np.minimum.outer(result.mu_trans, result.mu_rot))
    assert act[Z, NL] == act[Z, NS] == act[PS, NL] == act[PS, NS] == 0.5
    assert np.count_nonzero(act) == 4
    # e_rot is NL/NS, so translation is damped to Z and NS/Z; rotation follows e_rot
    np.testing.assert_allclose(result.out_trans_cut, [0, 0, 0.5, 0, 0])
    np.testing.assert_allclose(result.out_rot_cut, [0.5, 0.5, 0, 0, 0])


def test_single_active_set_defuzzifies_to_its_centre(controller):
    result = controller(2.0, 0.0)  # only rule (PL, Z) fires, fully
    assert result.translation_mm == pytest.approx(5.0, abs=1e-4)
    assert result.rotation_deg == pytest.approx(0.0, abs=1e-9)
    result = controller(0.0, -60.0)  # only (Z, NL): hold depth, rotate NL
    assert result.translation_mm == pytest.approx(0.0, abs=1e-9)
    assert result.rotation_deg == pytest.approx(-30.0, abs=1e-4)


def test_inputs_beyond_outermost_centres_saturate(controller):
    edge, far = controller(2.0, -60.0), controller(7.5, -400.0)
    np.testing.assert_array_equal(far.mu_trans, [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(far.mu_rot, [1, 0, 0, 0, 0])
    assert far.translation_mm == edge.translation_mm
    assert far.rotation_deg == edge.rotation_deg
    assert far.e_trans_cm == 7.5  # the record keeps the raw input


@pytest.mark.parametrize(
    ("e_trans", "e_rot", "match"),
    [
        (float("nan"), 0.0, "e_trans_cm = nan"),
        (0.0, float("inf"), "e_rot_deg = inf"),
        (np.array([0.0, 1.0, np.nan]), 0.0, r"e_trans_cm = nan at index \(2,\)"),
        ("far", 0.0, "e_trans_cm = 'far'; expected a finite signed translation error, cm"),
    ],
)
def test_non_finite_input_raises(controller, e_trans, e_rot, match):
    with pytest.raises(FuzzyInputError, match=match) as info:
        controller(e_trans, e_rot)
    assert isinstance(info.value, CathlogError) and isinstance(info.value, ValueError)
    assert not isinstance(info.value, ConfigError)


def test_negating_both_inputs_negates_both_outputs(controller):
    e_trans, e_rot = np.meshgrid(np.linspace(-2.5, 2.5, 23), np.linspace(-70, 70, 29))
    pos, neg = controller(e_trans, e_rot), controller(-e_trans, -e_rot)
    np.testing.assert_allclose(neg.translation_mm, -pos.translation_mm, atol=1e-9)
    np.testing.assert_allclose(neg.rotation_deg, -pos.rotation_deg, atol=1e-9)


def test_outputs_are_monotone_in_their_inputs(controller):
    line = np.linspace(-75.0, 75.0, 201)
    for e_trans in (-2.5, -1.5, 0.0, 0.3, 2.0):
        assert np.all(np.diff(controller(e_trans, line).rotation_deg) >= -1e-9)
    # with e_rot on a set centre each rule row has one consequent: exactly monotone
    line = np.linspace(-2.5, 2.5, 201)
    for e_rot in (-60.0, -30.0, 0.0, 30.0, 60.0):
        assert np.all(np.diff(controller(line, e_rot).translation_mm) >= -1e-9)
    # a larger rotation error asks for less translation, from full push to none
    push = controller(2.0, np.array([0.0, 30.0, 60.0])).translation_mm
    np.testing.assert_allclose(push, [5.0, 2.5, 0.0], atol=1e-4)


def test_translation_dip_of_max_aggregation_stays_small(controller):
    # Between set centres the max (eq. 8) lets the Z clip level dip, so the translation
    # command may fall slightly as e_trans grows; the docstring bounds it at 0.14 mm.
    line = np.linspace(-2.5, 2.5, 201)
    dips = []
    for e_rot in np.linspace(-75.0, 75.0, 61):  # one line at a time keeps the batch small
        translation = controller(line, e_rot).translation_mm
        dips.append(np.max(np.maximum.accumulate(translation) - translation))
    assert 0.05 < max(dips) < 0.14


def test_batch_matches_one_call_at_a_time(controller):
    e_trans = np.array([[-2.2, -0.4, 0.0], [0.7, 1.3, 3.0]])
    e_rot = np.array([-61.0, 5.0, 44.0])
    batch = controller(e_trans, e_rot)
    assert batch.translation_mm.shape == (2, 3)
    assert batch.rule_activation.shape == (2, 3, 5, 5)
    assert batch.out_rot_membership.shape == (2, 3, batch.out_rot_universe_deg.size)
    for i, j in np.ndindex(2, 3):
        one = controller(e_trans[i, j], e_rot[j])
        assert isinstance(one.translation_mm, float)
        assert batch.translation_mm[i, j] == pytest.approx(one.translation_mm, abs=1e-12)
        assert batch.rotation_deg[i, j] == pytest.approx(one.rotation_deg, abs=1e-12)
        np.testing.assert_allclose(batch.rule_activation[i, j], one.rule_activation)


def test_crisp_output_is_centroid_of_aggregated_membership(controller):
    result = controller(0.8, -17.0)
    u, mf = result.out_trans_universe_mm, result.out_trans_membership
    assert result.translation_mm == pytest.approx(centroid(u, mf), abs=1e-12)
    # aggregation is the max of the clipped output sets
    assert mf.max() == pytest.approx(result.out_trans_cut.max())
    with pytest.raises(ValueError, match="read-only"):
        result.out_trans_universe_mm[0] = 0.0


def test_weighted_mean_is_eq9_as_printed():
    controller = FuzzyController(FuzzyConfig(defuzzification="weighted_mean"))
    result = controller(0.25, 0.0)  # cuts: translation Z 0.75, PS 0.25
    assert result.translation_mm == pytest.approx((0.75 * 0.0 + 0.25 * 2.5) / 1.0)
    result = controller(0.0, 40.0)  # cuts: rotation PS 2/3, PL 1/3
    assert result.rotation_deg == pytest.approx(2 / 3 * 15.0 + 1 / 3 * 30.0)


def test_to_dict_is_plain_and_json_serialisable(controller):
    record = controller(0.5, -45.0).to_dict()
    assert set(record) == {f.name for f in fields(FuzzyResult)}
    assert isinstance(record["translation_mm"], float)
    assert isinstance(record["mu_trans"], list) and isinstance(record["mu_trans"][0], float)
    assert len(record["rule_activation"]) == 25
    assert record["rule_activation"][5 * Z + NL] == 0.5
    assert json.loads(json.dumps(record)) == record


def test_default_rule_table():
    assert len(DEFAULT_RULES) == 25
    table = {(t, r): (out_t, out_r) for t, r, out_t, out_r in DEFAULT_RULES}
    assert all(out_r == r for (_, r), (_, out_r) in table.items())
    assert table["PL", "Z"] == ("PL", "Z") and table["PL", "PS"] == ("PS", "PS")
    assert all(table[t, r][0] == "Z" for t in SET_NAMES for r in ("NL", "PL"))


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"trans_centers_cm": (-2, -1, 0, 1)}, "trans_centers_cm"),
        ({"rot_centers_deg": (-60, -30, 0, 0, 60)}, "rot_centers_deg"),
        ({"out_trans_centers_mm": (-5, -2.5, float("nan"), 2.5, 5)}, "out_trans_centers_mm"),
        ({"trans_half_width_cm": 0.0}, "trans_half_width_cm"),
        ({"rot_half_width_deg": 10.0}, "rot_half_width_deg"),  # leaves gaps between sets
        ({"out_rot_half_width_deg": "wide"}, "out_rot_half_width_deg"),
        ({"rules": DEFAULT_RULES[:-1]}, "rules"),
        ({"rules": (*DEFAULT_RULES[:-1], DEFAULT_RULES[0])}, "rules"),
        ({"rules": (*DEFAULT_RULES[:-1], ("PL", "PL", "XL", "PL"))}, "rules"),
        ({"n_samples": 10}, "n_samples"),
        ({"defuzzification": "mom"}, "defuzzification"),
    ],
)
def test_bad_config_names_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field):
        FuzzyConfig(**overrides)


def test_config_normalises_lists_to_tuples():
    config = FuzzyConfig(trans_centers_cm=[-2, -1, 0, 1, 2], rules=[list(r) for r in DEFAULT_RULES])
    assert config == FuzzyConfig()
    hash(config)  # frozen and hashable, so it can key caches and be saved with the output


def test_pixel_mappings():
    assert px_to_cm(215.0) == pytest.approx(2.5)
    np.testing.assert_allclose(px_to_cm(np.array([0.0, 86.0, -43.0])), [0.0, 1.0, -0.5])
    assert px_to_cm(100.0, full_scale_px=100.0, full_scale_cm=1.0) == pytest.approx(1.0)
    np.testing.assert_allclose(bend_px_to_deg(np.array([80.0, 40.0, 0.0])), [0.0, 45.0, 90.0])
    assert bend_px_to_deg(0.0) == pytest.approx(80 * 1.125)
    assert bend_px_to_deg(0.0, e_max_px=60.0) == pytest.approx(90.0)  # derives 1.5 deg/px
    assert bend_px_to_deg(0.0, e_max_px=60.0, deg_per_px=1.0) == pytest.approx(60.0)
    with pytest.raises(ConfigError, match="e_max_px"):
        bend_px_to_deg(10.0, e_max_px=0.0)
    with pytest.raises(ConfigError, match="full_scale_px"):
        px_to_cm(10.0, full_scale_px=-1.0)


def _skfuzzy_simulation(controller: FuzzyController):
    """The same sets and rules built with scikit-fuzzy's control API."""
    pytest.importorskip("skfuzzy")
    return skfuzzy_simulation(controller)


def test_agrees_with_scikit_fuzzy_on_a_grid(controller):
    simulation = _skfuzzy_simulation(controller)
    # 11 x 11, including errors beyond the outermost centres (saturation)
    e_trans, e_rot = np.meshgrid(np.linspace(-2.5, 2.5, 11), np.linspace(-75, 75, 11))
    ours = controller(e_trans, e_rot)
    for idx in np.ndindex(e_trans.shape):
        simulation.input["e_trans"] = e_trans[idx]
        simulation.input["e_rot"] = e_rot[idx]
        simulation.compute()
        assert ours.translation_mm[idx] == pytest.approx(
            simulation.output["translation"], abs=1e-3
        ), idx
        assert ours.rotation_deg[idx] == pytest.approx(simulation.output["rotation"], abs=1e-3)


def test_centroid_matches_scikit_fuzzy_defuzz():
    fuzz = pytest.importorskip("skfuzzy")
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(-3.0, 3.0, 40))
    mf = rng.uniform(0.0, 1.0, 40)
    assert centroid(x, mf) == pytest.approx(fuzz.defuzz(x, mf, "centroid"), rel=1e-12)
