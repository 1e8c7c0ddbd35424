"""Simulation: phantom geometry and file format, catheter kinematics, camera, Gymnasium env.

Knows nothing of SB3, MCAP or rerun.
"""

from cathlog.sim.camera import Camera, CameraConfig, Frame
from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterConfig, CatheterSim, TipPose
from cathlog.sim.env import BifurcationNavEnv, EnvConfig, Pose2D
from cathlog.sim.phantom import CameraSpec, Phantom, builtin_names, parse_phantom

__all__ = [
    "BifurcationNavEnv",
    "Camera",
    "CameraConfig",
    "CameraSpec",
    "CatheterConfig",
    "CatheterSim",
    "EnvConfig",
    "Frame",
    "Phantom",
    "Pose2D",
    "TipPose",
    "builtin_names",
    "load_phantom",
    "parse_phantom",
]
