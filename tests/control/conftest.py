from __future__ import annotations

import pytest

from cathlog.sim.env import BifurcationNavEnv
from tests.control.worlds import make_env


@pytest.fixture
def tiny_env() -> BifurcationNavEnv:
    """Renal phantom, 192x144 camera, ground-truth observations."""
    return make_env()
