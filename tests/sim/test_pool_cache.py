"""A pool's anatomies are built once (camera scene, roadmap, route) and reused at each reset."""

from __future__ import annotations

from cathlog.sim import env as env_module
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv

TINY = CameraConfig(width_px=192, height_px=144)


def test_a_pool_builds_each_anatomy_once_and_keeps_the_first_pool_cache(monkeypatch):
    builds = []
    build = BifurcationNavEnv._build

    def counting(self, phantom):
        builds.append(phantom.name)
        return build(self, phantom)

    monkeypatch.setattr(BifurcationNavEnv, "_build", counting)
    monkeypatch.setattr(env_module, "POOL_CACHE", 2)
    env = BifurcationNavEnv(
        phantom="family:renal?pool=3&seed=50", obs_mode="privileged", camera=TINY
    )
    for s in range(9):  # three rounds through the pool's three anatomies
        env.reset(seed=s)
    # the first two drawn stay built; the third (beyond POOL_CACHE) is built at each visit:
    # a pool that cycles through its seeds would miss every time if the cache evicted
    assert sorted(env._anatomies) == [50, 51]
    assert builds.count("renal-50") == 1 and builds.count("renal-51") == 1
    assert builds.count("renal-52") == 3
    camera = env._anatomies[51][2]
    env.reset(seed=1)
    assert env.camera is camera and env.phantom.name == "renal-51"
