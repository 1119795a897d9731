"""dualdeblur: blind motion deblurring for dual-lens (tele + wide) cameras.

Implements the depth-aware dual-lens blur model and the DL-BMD method of
Mahesh Mohan, Girish and Rajagopalan, "Unconstrained Motion Deblurring for
Dual-lens Cameras", ICCV 2019.
"""

from .blur import LensBlur
from .camera import Lens, Rig, RigError, read_rig, write_rig
from .poses import PoseGrid, carry_support, pose_grid

__version__ = "0.1.0"

__all__ = [
    "Lens",
    "LensBlur",
    "PoseGrid",
    "Rig",
    "RigError",
    "__version__",
    "carry_support",
    "pose_grid",
    "read_rig",
    "write_rig",
]
