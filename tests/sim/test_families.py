"""Anatomy families: deterministic, valid, inside the view, checked; the env draws them."""

import json

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.errors import ConfigError, PhantomError
from cathlog.sim import families
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv
from cathlog.sim.families import checks, geometry, ranges
from cathlog.sim.phantom import parse_phantom

TINY = CameraConfig(width_px=96, height_px=72)
FAMILIES = families.family_names()


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_bytes_other_seed_other_anatomy(family):
    a, b = families.generate(family, 3), families.generate(family, 3)
    assert a.text == b.text and a.attempt == b.attempt
    assert families.generate(family, 4).text != a.text


@pytest.mark.parametrize("family", FAMILIES)
def test_generated_files_load_name_their_seed_and_fit_the_view(family):
    for seed in range(6):
        g = families.generate(family, seed)
        p = parse_phantom(g.text)  # the loader's own checks, from the text alone
        doc = json.loads(g.text)
        gen = doc["generator"]
        assert (gen["family"], gen["seed"], gen["attempt"]) == (family, seed, g.attempt)
        assert gen["version"] == families.GENERATOR_VERSION
        assert checks.check_phantom(p) == ""
        for v in p.vessels.values():  # every centerline inside the image
            assert np.all(np.abs(v.pos[:, 0]) < ranges.HALF_W_MM)
            assert np.all(np.abs(v.pos[:, 1]) < ranges.HALF_H_MM)
        x = checks._route_points(p)[:, 0]
        assert ranges.VIEW_X_MM[0] < x.min() and x.max() < ranges.VIEW_X_MM[1]
        assert p.target.vessel in p.vessels and len(p.route()) >= 2


def test_rejected_candidates_are_redrawn_and_reported():
    # find a seed whose first candidate fails the checks: it is replaced, and says why
    for seed in range(40):
        g = families.generate("arch", seed)
        if g.attempt:
            break
    else:
        pytest.skip("no redrawn arch candidate in seeds 0..39")
    assert len(g.rejected) == g.attempt and all(reason for _, reason in g.rejected)
    text0, _ = families.candidate("arch", seed, 0)
    assert checks.check_phantom(parse_phantom(text0)) == g.rejected[0][1]
    assert g.text == families.candidate("arch", seed, g.attempt)[0]


def test_renal_ranges_are_drawn_from():
    takeoffs, tilts, sides = [], [], set()
    for seed in range(25):
        params = families.generate("renal", seed).params
        takeoffs.append(params["target_takeoff_deg"])
        tilts.append(params["target_tilt_deg"])
        sides.add((params["access"], params["target_side"]))
    r = ranges.RenalRanges()
    assert min(takeoffs) >= r.renal_takeoff_deg[0] - 1 and max(takeoffs) <= 95
    assert max(takeoffs) > 60  # steep take-offs are drawn
    assert min(tilts) < -10 and max(tilts) > 10  # out of the image plane, both ways
    assert len(sides) == 4  # left/right access x ipsi/contralateral target


def test_mirrored_anatomy_swaps_side_names():
    spec = geometry.PhantomSpec(
        "m",
        "",
        [
            geometry.VesselSpec("trunk", None, np.array([[0.0, 0, 0], [10, 0, 0]]), 3.0),
            geometry.VesselSpec("branch_l_r", "trunk", np.array([[10.0, 0, 0], [20, 5, 0]]), 2.5),
        ],
        ("branch_l_r", 5.0, 4.0),
    )
    m = spec.mirrored(swap_sides=True)
    assert [v.id for v in m.vessels] == ["trunk", "branch_r_l"]
    assert m.vessels[1].parent == "trunk" and m.target[0] == "branch_r_l"
    assert m.vessels[1].dense[-1][0] == -20


def test_checks_catch_overlap_and_crowded_junctions(example_y_path):
    base = json.loads(example_y_path.read_text())
    p = parse_phantom(json.dumps(base))
    assert checks._overlap(p) == ""
    # a second daughter running along the first one, away from their junction, overlaps
    clone = json.loads(json.dumps(base))
    twin = dict(clone["vessels"][1])
    twin["id"] = "twin"
    twin["centerline"] = [[c[0], c[1] + 0.5, c[2] + 3.0] for c in twin["centerline"]]
    twin["centerline"][0] = clone["vessels"][1]["centerline"][0]
    clone["vessels"].append(twin)
    assert "overlap" in checks.check_phantom(parse_phantom(json.dumps(clone)))


@pytest.mark.parametrize(
    "text, fix",
    [
        ("family:kidney", "families: renal, arch, bifurcation"),
        ("family:renal?pool=0", "pool must be >= 1"),
        ("family:renal?pool=x", "not a whole number"),
        ("family:renal?size=3", "unknown option 'size'"),
        ("family:renal?seed=4", "add pool=N"),
    ],
)
def test_bad_family_arguments_get_one_config_error(text, fix):
    with pytest.raises(ConfigError, match=fix):
        BifurcationNavEnv(phantom=text, obs_mode="privileged", camera=TINY)


def test_family_spec_round_trips_and_maps_episode_seeds_to_pool_seeds():
    spec = families.parse_family("family:arch?pool=5&seed=10")
    assert str(spec) == "family:arch?pool=5&seed=10" and spec == families.parse_family(str(spec))
    assert [spec.phantom_seed(s) for s in (0, 4, 5, 12)] == [10, 14, 10, 12]
    assert families.parse_family("family:renal").phantom_seed(123) == 123
    assert families.phantom_label("family:renal?pool=50") == "family-renal-pool50"
    with pytest.raises(PhantomError):
        families.candidate("renal", -1, 0)


def test_env_draws_the_episode_seeds_anatomy():
    env = BifurcationNavEnv(phantom="family:renal", obs_mode="privileged", camera=TINY)
    _, info = env.reset(seed=7)
    g = families.generate("renal", 7)
    assert env.phantom.source == g.text
    assert info[K.INFO_PHANTOM]["seed"] == 7 and info[K.INFO_PHANTOM]["family"] == "renal"
    first = env.phantom.name
    env.reset(seed=8)
    assert env.phantom.name == "renal-8" != first
    obs, _, _, _, info = env.step(np.array([0.5, 0.0]))
    assert info[K.INFO_PHANTOM]["name"] == "renal-8" and obs.shape == (len(K.OBS_NAMES),)
    env.reset(seed=7)  # back to seed 7: the same anatomy and the same start
    assert env.phantom.source == g.text


def test_same_seed_same_episode_on_a_family():
    def trajectory(seed):
        env = BifurcationNavEnv(phantom="family:bifurcation", obs_mode="privileged", camera=TINY)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(5):
            obs, r, term, trunc, _ = env.step(np.array([0.6, 0.2]))
            out.append(np.append(obs, r))
            if term or trunc:
                break
        return np.concatenate(out)

    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3)[:12], trajectory(4)[:12])


def test_pool_cycles_through_its_anatomies_and_keeps_them_built():
    env = BifurcationNavEnv(phantom="family:arch?pool=2&seed=5", obs_mode="privileged")
    names = []
    for s in range(4):
        env.reset(seed=s)
        names.append(env.phantom.name)
    assert names == ["arch-5", "arch-6", "arch-5", "arch-6"]
    assert sorted(env._anatomies) == [5, 6]
    camera = env.camera
    env.reset(seed=2)
    assert env.camera is camera or env.phantom.name == "arch-5"


def test_a_loaded_generated_phantom_names_its_family_in_the_config():
    g = families.generate("renal", 2)
    env = BifurcationNavEnv(phantom=g.phantom, obs_mode="privileged", camera=TINY)
    assert env.config.phantom == "family:renal?pool=1&seed=2"
    _, info = env.reset(seed=0)  # a phantom given as an object stays: no redraw
    assert env.phantom is g.phantom and info[K.INFO_PHANTOM]["seed"] == 2
    again = BifurcationNavEnv(phantom=env.config.phantom, obs_mode="privileged", camera=TINY)
    again.reset(seed=99)
    assert again.phantom.source == g.text


def test_load_phantom_reads_one_generated_anatomy_and_refuses_a_whole_family():
    from cathlog.sim.catalog import load_phantom

    assert load_phantom("family:arch?pool=1&seed=4").source == families.generate("arch", 4).text
    with pytest.raises(PhantomError, match=r"pool=1&seed=S"):
        load_phantom("family:arch")


def test_phantom_show_draws_a_generated_anatomy(tmp_path, capsys):
    from cathlog.cli import main

    out = tmp_path / "renal-3.png"
    assert main(["phantom", "show", "family:renal?pool=1&seed=3", "--out", str(out)]) == 0
    assert out.stat().st_size > 0 and "renal-3" in capsys.readouterr().out
