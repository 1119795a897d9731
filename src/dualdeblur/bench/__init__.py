"""The paper's experiments on simulated captures (Table S1, thesis Table 5.2, Figs. S1-S3).

:mod:`.harness` runs every method on the same captures and scores them;
:mod:`.tables` writes Table S1 and the ablation; :mod:`.analyses` the
analyses of Figs. S1-S3; :mod:`.cli` the ``dualdeblur bench`` command.
"""

from .analyses import (
    cor_sensitivity,
    depth_noise,
    homography_error,
    image_noise,
    prior_effect,
    psf_depth,
)
from .harness import (
    BORDER,
    DEFAULT_SIZE,
    METHODS,
    QUICK_SIZE,
    Estimate,
    bench_settings,
    make_capture,
    pipeline_method,
    run_methods,
    score,
)
from .tables import ablation, table_s1

__all__ = [
    "BORDER",
    "DEFAULT_SIZE",
    "METHODS",
    "QUICK_SIZE",
    "Estimate",
    "ablation",
    "bench_settings",
    "cor_sensitivity",
    "depth_noise",
    "homography_error",
    "image_noise",
    "make_capture",
    "pipeline_method",
    "prior_effect",
    "psf_depth",
    "run_methods",
    "score",
    "table_s1",
]
