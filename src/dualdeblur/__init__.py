"""dualdeblur: blind motion deblurring for dual-lens (tele + wide) cameras.

Implements the depth-aware dual-lens blur model and the DL-BMD method of
Mahesh Mohan, Girish and Rajagopalan, "Unconstrained Motion Deblurring for
Dual-lens Cameras", ICCV 2019.
"""

__version__ = "0.1.0"  # before the imports: submodules read it

from .allocator import tune_allocator  # noqa: E402
from .blur import LensBlur  # noqa: E402
from .camera import Lens, Rig, RigError, read_rig, write_rig  # noqa: E402
from .pipeline import Result, Settings, deblur  # noqa: E402
from .poses import PoseGrid, carry_support, pose_grid  # noqa: E402

__all__ = [
    "Lens",
    "LensBlur",
    "PoseGrid",
    "Result",
    "Rig",
    "RigError",
    "Settings",
    "__version__",
    "carry_support",
    "deblur",
    "pose_grid",
    "read_rig",
    "tune_allocator",
    "write_rig",
]
