"""The paper's experiments on simulated captures (Table S1, thesis Table 5.2, Figs. S1-S3).

:mod:`.spec` holds the set-up every experiment shares (sizes, blur, settings,
captures, argument checks); :mod:`.harness` runs every method on the same
captures and scores them; :mod:`.tables` writes Table S1 and the ablation;
one module per figure experiment, named after the figure (:mod:`.fig_s1_psf_depth`,
:mod:`.fig_s2a_homography`, :mod:`.fig_s2b_cor`, :mod:`.fig_s2c_image_noise`,
:mod:`.fig_s2d_depth_noise`, :mod:`.fig_s3_prior`), each exporting one function
(:func:`psf_depth`, :func:`homography_error`, :func:`cor_sensitivity`,
:func:`image_noise`, :func:`depth_noise`, :func:`prior_effect`); :mod:`.gains` the mean gains over
the blurred input from Table S1 CSV files. The ``dualdeblur bench`` command
is :mod:`dualdeblur.cli.bench`.
"""

from .fig_s1_psf_depth import psf_depth
from .fig_s2a_homography import homography_error
from .fig_s2b_cor import cor_sensitivity
from .fig_s2c_image_noise import image_noise
from .fig_s2d_depth_noise import depth_noise, noisy_depth
from .fig_s3_prior import mdf_errors, prior_effect
from .gains import format_gains, mean_gains, read_scores
from .harness import (
    METHODS,
    TABLE_METHODS,
    Estimate,
    pipeline_method,
    run_methods,
    score,
)
from .spec import BORDER, DEFAULT_SIZE, QUICK_SIZE, bench_settings, make_capture
from .tables import ablation, ablation_steps, table_s1

__all__ = [
    "BORDER",
    "DEFAULT_SIZE",
    "METHODS",
    "QUICK_SIZE",
    "TABLE_METHODS",
    "Estimate",
    "ablation",
    "ablation_steps",
    "bench_settings",
    "cor_sensitivity",
    "depth_noise",
    "format_gains",
    "homography_error",
    "image_noise",
    "make_capture",
    "mdf_errors",
    "mean_gains",
    "noisy_depth",
    "pipeline_method",
    "prior_effect",
    "psf_depth",
    "read_scores",
    "run_methods",
    "score",
    "table_s1",
]
