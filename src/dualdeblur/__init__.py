"""dualdeblur: blind motion deblurring for dual-lens (tele + wide) cameras.

Implements the depth-aware dual-lens blur model and the DL-BMD method of
Mahesh Mohan, Girish and Rajagopalan, "Unconstrained Motion Deblurring for
Dual-lens Cameras", ICCV 2019.
"""

from ._version import __version__
from .allocator import tune_allocator
from .blur import LensBlur
from .camera import Lens, Rig, RigError, read_rig, write_rig
from .pipeline import Result, Settings, Steps, deblur
from .poses import PoseGrid, carry_support, pose_grid

__all__ = [
    "Lens",
    "LensBlur",
    "PoseGrid",
    "Result",
    "Rig",
    "RigError",
    "Settings",
    "Steps",
    "__version__",
    "carry_support",
    "deblur",
    "pose_grid",
    "read_rig",
    "tune_allocator",
    "write_rig",
]
