"""Uniform-kernel blind deblurring with an L0 gradient prior (Pan et al., CVPR 2014).

A single-image, spatially invariant baseline: the photo is modelled as
``y = k * x + n`` with one blur kernel ``k`` for the whole image. This is
J. Pan, Z. Hu, Z. Su and M.-H. Yang, "Deblurring Text Images via
L0-Regularized Intensity and Gradient Prior", CVPR 2014 (called *Pan 2014*
below), in its gradient-only form for natural images, which is also close to
L. Xu, S. Zheng and J. Jia, "Unnatural L0 Sparse Representation for Natural
Image Deblurring", CVPR 2013. Where the paper leaves a detail open, the
authors' released MATLAB code (``blind_deconv.m``, ``blind_deconv_main.m``,
``L0Restoration.m``, ``estimate_psf.m``, ``ringing_artifacts_removal.m``) is
followed and named.

Modules: :mod:`~dualdeblur.baselines.l0.primitives` (checks, FFT helpers,
periodic padding, down-sampling), :mod:`~dualdeblur.baselines.l0.deconvolution`
(latent and final steps), :mod:`~dualdeblur.baselines.l0.kernel` (kernel
step), :mod:`~dualdeblur.baselines.l0.driver` (the blind driver).

Kernel estimation (grey image, the channel mean of
:func:`dualdeblur.colour.grey`; coarse to fine; Pan 2014 Alg. 1 and 3):

* pyramid with ratio ``1/sqrt(2)`` until the kernel is about 5 px
  (``blind_deconv.m``); the kernel of each scale is resampled to the next and
  re-centred on its centroid;
* ``ITERATIONS_PER_SCALE`` alternations per scale of

  1. latent step (Pan 2014 Eq. 4-8, half-quadratic splitting of Xu et al.
     2011, "Image smoothing via L0 gradient minimization")::

         x = argmin_x ||k * x - y||^2 + lambda_pixel ||x||_0 + lambda_grad ||grad x||_0

  2. kernel step (Pan 2014 Eq. 9, closed form in the Fourier domain; or, with
     ``kernel_solver="cg"``, restricted to the window as ``estimate_psf.m``)::

         k = argmin_k ||grad x * k - grad y||^2 + gamma ||k||^2
         K = sum_d conj(F(d x)) F(d y) / (sum_d |F(d x)|^2 + gamma),   d in {dx, dy}

     cropped to the kernel window; negative entries and entries below
     ``kernel_threshold * max`` set to 0, connected components (8-neighbour)
     of mass below ``min_component_mass`` removed, normalised to sum 1;

  3. ``lambda <- max(lambda * LAMBDA_DECAY, LAMBDA_FLOOR)`` for both weights
     (Pan 2014 Alg. 3: ``lambda / 1.1`` down to ``1e-4``); the weights are
     carried over to the next scale.

Final image (Pan 2014 §5 "final latent image", ``ringing_artifacts_removal.m``)
on the full-size input: ``I_l``, deconvolution with a Laplacian (L1 gradient,
anisotropic TV) prior by half-quadratic splitting, channel by channel;
``I_0``, the L0 latent step with ``lambda_l0`` (threshold joint over
channels); result ``I_l - weight_ring * BF(I_l - I_0)`` with a bilateral
filter ``BF`` (sigma 3 px, range 0.1) that smooths the fine texture out of
the difference and keeps its larger waves, the ringing.

Conventions
-----------
* Images are float in [0, 1], ``(H, W)`` grey or ``(H, W, 3)`` RGB; results
  are float32.
* A kernel is ``(k, k)`` with ``k`` odd, non-negative, sum 1, and acts by
  convolution (not correlation) about its centre pixel ``(k // 2, k // 2)``:
  ``y[i, j] = sum_{a, b} kernel[a, b] x[i - a + k // 2, j - b + k // 2]``,
  i.e. ``scipy.signal.fftconvolve(x, kernel, mode="same")``. A kernel drawn
  as an image shows the blur's path as it would look on a point light.
* Gradients are forward differences along x (columns) and y (rows).
* FFT steps assume periodic images; every image is first padded to a fast
  FFT size of at least ``H + k - 1`` by ``W + k - 1`` with a smooth periodic
  continuation (:func:`wrap_boundary`), and cropped back afterwards.
"""

from .deconvolution import (
    BETA_MAX,
    BILATERAL_SIGMA_RANGE,
    BILATERAL_SIGMA_SPACE,
    KAPPA,
    LAMBDA_GRAD,
    LAMBDA_L0_FINAL,
    LAMBDA_PIXEL_TEXT,
    LAMBDA_TV,
    WEIGHT_RING,
    final_deconvolve,
    l0_deconvolve,
    tv_l1_deconvolve,
)
from .driver import (
    COARSEST_KERNEL_PX,
    ITERATIONS_PER_SCALE,
    LAMBDA_DECAY,
    LAMBDA_FLOOR,
    SCALE_FACTOR,
    L0Result,
    kernel_similarity,
    l0_blind_deblur,
)
from .kernel import (
    CG_ITERATIONS,
    CG_TOL,
    GAMMA,
    KERNEL_THRESHOLD,
    MIN_COMPONENT_MASS,
    center_kernel,
    estimate_kernel,
)
from .primitives import wrap_boundary

__all__ = [
    "BETA_MAX",
    "BILATERAL_SIGMA_RANGE",
    "BILATERAL_SIGMA_SPACE",
    "CG_ITERATIONS",
    "CG_TOL",
    "COARSEST_KERNEL_PX",
    "GAMMA",
    "ITERATIONS_PER_SCALE",
    "KAPPA",
    "KERNEL_THRESHOLD",
    "LAMBDA_DECAY",
    "LAMBDA_FLOOR",
    "LAMBDA_GRAD",
    "LAMBDA_L0_FINAL",
    "LAMBDA_PIXEL_TEXT",
    "LAMBDA_TV",
    "MIN_COMPONENT_MASS",
    "SCALE_FACTOR",
    "WEIGHT_RING",
    "L0Result",
    "center_kernel",
    "estimate_kernel",
    "final_deconvolve",
    "kernel_similarity",
    "l0_blind_deblur",
    "l0_deconvolve",
    "tv_l1_deconvolve",
    "wrap_boundary",
]
