"""cathlog: record-and-replay toolkit for learning autonomous catheter steering.

Importing cathlog registers the Gymnasium env ``cathlog/BifurcationNav-v0`` (by entry point,
so nothing heavy is imported here).
"""

import gymnasium as _gym

from cathlog.constants import ENV_ID as _ENV_ID

__version__ = "0.1.0"

if _ENV_ID not in _gym.registry:
    _gym.register(id=_ENV_ID, entry_point="cathlog.sim.env:BifurcationNavEnv")
