"""Single-image baselines that dualdeblur is compared with.

* :func:`l0_blind_deblur` — uniform-kernel blind deblurring with an L0 gradient
  prior (Pan, Hu, Su & Yang, CVPR 2014), see :mod:`dualdeblur.baselines.l0`
  (which also exports the steps) and ``docs/baselines.md``.
* :func:`irls_deconvolve` — uniform-kernel non-blind deconvolution by IRLS with a
  sparse derivative prior (Levin, Fergus, Durand & Freeman, SIGGRAPH 2007), see
  :mod:`dualdeblur.baselines.irls`.
"""

from .irls import irls_deconvolve
from .l0 import L0Result, kernel_similarity, l0_blind_deblur

__all__ = ["L0Result", "irls_deconvolve", "kernel_similarity", "l0_blind_deblur"]
