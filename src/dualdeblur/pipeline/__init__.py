"""DL-BMD: the typed scale-space driver, its steps and settings (thesis §5.4).

:func:`deblur` runs the alternation of :class:`Steps` (depth, COR, MDF,
latent image) coarse to fine on a :class:`State`; :class:`Settings` holds the
adopted options. The ablations of the paper's evaluation are other steps:
:data:`NO_PRIOR`, :data:`PLAIN_PRIOR`, :data:`WITH_COR`, :data:`HOMOGRAPHY`.
"""

from ..camera import exposure_overlap
from .checks import ConsistencyError, check_pair
from .driver import DL_BMD, HOMOGRAPHY, NO_PRIOR, PLAIN_PRIOR, WITH_COR, Steps, deblur
from .settings import Settings, settings_dict
from .state import Result, State
from .steps import (
    CorStep,
    MdfStep,
    centre_mdfs,
    centre_output,
    depth_step,
    latent_step,
    no_prior,
    plain_prior,
    window_prior,
)

__all__ = [
    "DL_BMD",
    "HOMOGRAPHY",
    "NO_PRIOR",
    "PLAIN_PRIOR",
    "WITH_COR",
    "ConsistencyError",
    "CorStep",
    "MdfStep",
    "Result",
    "Settings",
    "State",
    "Steps",
    "centre_mdfs",
    "centre_output",
    "check_pair",
    "deblur",
    "depth_step",
    "exposure_overlap",
    "latent_step",
    "no_prior",
    "plain_prior",
    "settings_dict",
    "window_prior",
]
