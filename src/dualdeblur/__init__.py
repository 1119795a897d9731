"""dualdeblur: blind motion deblurring for dual-lens (tele + wide) cameras.

Implements the depth-aware dual-lens blur model and the DL-BMD method of
Mahesh Mohan, Girish and Rajagopalan, "Unconstrained Motion Deblurring for
Dual-lens Cameras", ICCV 2019.
"""

import importlib

from ._version import __version__

# The public names load their modules on first use (PEP 562): ``import dualdeblur``
# itself stays light, so that the ``dualdeblur`` command can install its Ctrl-C handler
# before numpy, OpenCV and SciPy load (dualdeblur.cli).
_EXPORTS = {
    "tune_allocator": "allocator",
    "LensBlur": "blur",
    "Lens": "camera",
    "Rig": "camera",
    "RigError": "camera",
    "read_rig": "camera",
    "write_rig": "camera",
    "Result": "pipeline",
    "Settings": "pipeline",
    "Steps": "pipeline",
    "deblur": "pipeline",
    "PoseGrid": "poses",
    "carry_support": "poses",
    "pose_grid": "poses",
}

__all__ = [  # the names of _EXPORTS and the version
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


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dualdeblur' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
