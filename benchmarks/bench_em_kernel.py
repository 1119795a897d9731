"""Does a marginal-likelihood kernel update remove the output-pose bias? A uniform-blur prototype.

The real pairs of ``benchmarks/bench_real_pairs.py`` are blurred by one
shake kernel (COR 0, depth infinite), so their MDF is a 2-D kernel and the
question of issue 21, item 1 can be asked without the pose machinery: does
an estimator that integrates the latent image out (Levin, Weiss, Durand &
Freeman, CVPR 2011, "Efficient marginal likelihood optimization in blind
deconvolution": EM with a Gaussian-scale-mixture prior on the latent
derivatives and a diagonal posterior covariance) move DL-BMD's kernel to
where the written image sits at the true mean pose?

For each pair and seed: the left view blurred as the bench blurs it
(grey, noise 1/255, 8 bits); DL-BMD's narrow PSF at the image centre (the
pipeline's default settings); ``--iterations`` EM updates started from it
(``em``) and from the true kernel (``em@truth``: the estimator's own fixed
point near the truth). Each kernel is scored by the same non-blind step,
Levin et al. 2007's IRLS (:func:`dualdeblur.baselines.irls_deconvolve`),
its result moved by the kernel's centroid (the output pose,
docs/model.md): grey PSNR of the left view (8 px border) as written and
after the best translation, and that translation (px, row / column).

EM, in the derivative domain (``d`` = horizontal and vertical forward
differences, each its own latent image, "valid" convolution so the
borders are unobserved):

* E-step: the mean ``mu_d`` solves ``(A^T A + eta^2 W_d) mu = A^T y_d`` (CG,
  warm-started), the variance ``c_q = eta^2 / (diag(A^T A)_q + eta^2 w_q)``,
  the GSM weights ``w_q = E[1 / s^2 | mu_q^2 + c_q]``;
* M-step: ``k = argmin_{k >= 0} k^T (X^T X + sum_q c_q I) k - 2 k^T X^T y``
  (``X`` the latent derivative's shifted copies on a random subset of
  the observed pixels, rescaled to the whole image), normalised to sum 1.

The GSM (4 zero-mean components) is fitted by EM to the derivatives of
``skimage.data.camera`` (not one of the pairs). ``eta`` is the bench's
noise, 1/255 (``--eta-scale`` multiplies it). ``--c2f N`` adds EM from
scratch over ``N`` scales (``em-c2f``, :func:`em_coarse_to_fine`;
``--trace`` prints its kernel's ``sum k^2`` at each scale, and the same
from the true kernel resized to that scale).

Usage::

    python benchmarks/bench_em_kernel.py [--pairs motorcycle,astronaut,coffee]
        [--seeds 0,1] [--iterations 15] [--eta-scale 1] [--c2f N [--trace]]
        [--samples S] [--oracle-prior]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage
from skimage import data as skdata

from dualdeblur.baselines import irls_deconvolve
from dualdeblur.baselines.irls import ValidConvolution
from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.metrics import psnr, psnr_aligned
from dualdeblur.metrics.registration import align_translation
from dualdeblur.pipeline import Settings, deblur
from dualdeblur.solve.latent import conjugate_gradient
from dualdeblur.solve.mdf import nonneg_lasso_gram

sys.path.insert(0, str(Path(__file__).parent))
from bench_real_pairs import BORDER, blur, make_pair, shake_kernel  # noqa: E402

BLUR_PX = 15.0
ROWS = 6000


def fit_gsm(img: np.ndarray | None = None, n_comp: int = 4, iters: int = 200):
    """Zero-mean Gaussian scale mixture of an image's derivatives: (weights, variances).

    ``img`` None: the held-out ``skimage.data.camera`` at 370x370.
    """
    if img is None:
        img = skdata.camera().astype(np.float64) / 255.0
        img = cv2.resize(img, (370, 370), interpolation=cv2.INTER_AREA)
    g = np.concatenate([np.diff(img, axis=1).ravel(), np.diff(img, axis=0).ravel()])
    pi = np.full(n_comp, 1.0 / n_comp)
    var = np.logspace(-6, -1, n_comp)
    g2 = g[:, None] ** 2
    for _ in range(iters):
        logp = np.log(pi) - 0.5 * np.log(var) - 0.5 * g2 / var
        r = np.exp(logp - logp.max(axis=1, keepdims=True))
        r /= r.sum(axis=1, keepdims=True)
        pi = r.mean(axis=0)
        var = np.maximum((r * g2).sum(axis=0) / r.sum(axis=0), 1e-8)
    return pi, var


def gsm_weights(m2: np.ndarray, pi, var) -> np.ndarray:
    """``E[1 / s^2]`` under the GSM's posterior over its components given ``E[g^2] = m2``."""
    logp = np.log(pi) - 0.5 * np.log(var) - 0.5 * m2[..., None] / var
    r = np.exp(logp - logp.max(axis=-1, keepdims=True))
    r /= r.sum(axis=-1, keepdims=True)
    return (r / var).sum(axis=-1)


def derivatives(b: np.ndarray) -> list[np.ndarray]:
    return [b[:, 1:] - b[:, :-1], b[1:, :] - b[:-1, :]]


def em_kernel(
    blurred: np.ndarray, k0: np.ndarray, gsm, eta: float, iterations: int, rng, samples: int = 0
):
    """EM updates of a uniform kernel from ``k0`` (module docstring).

    ``samples > 0``: Monte-Carlo EM instead of the diagonal covariance. The
    E-step draws that many exact samples of the Gaussian posterior
    (perturb-and-MAP, Papandreou & Yuille 2010: ``(A^T A + eta^2 W) x =
    A^T (y + eta e1) + eta^2 W^(1/2) e2``), the GSM weights use their mean
    square, and the M-step's ``X^T X`` is their mean (the latent image's
    covariance at every lag, not only at 0).
    """
    pi, var = gsm
    k = k0 / k0.sum()
    r = k.shape[0] // 2
    taps = np.mgrid[-r : r + 1, -r : r + 1].reshape(2, -1)
    ys = derivatives(blurred.astype(np.float64))
    mus = [None, None]
    eta2 = 2.0 * eta**2  # the noise of a difference of two pixels
    for _ in range(iterations):
        C = np.zeros((taps.shape[1],) * 2)
        d = np.zeros(taps.shape[1])
        for i, y in enumerate(ys):
            A = ValidConvolution(k, y.shape)
            diag = ValidConvolution(k**2, y.shape).adjoint(A.embed(np.ones_like(y)))
            rhs = A.adjoint(A.embed(y))
            mu = np.zeros(A.shape) if mus[i] is None else mus[i]
            c = np.full(A.shape, var.max())
            for step in range(3):  # E-step: weights, mean, variance
                w = gsm_weights(mu**2 + c, pi, var)

                def solve(b, x0, w=w, A=A):
                    """``(A^T A + eta^2 W) x = b`` by CG from ``x0``."""
                    return conjugate_gradient(
                        lambda v: A.adjoint(A.forward(v)) + eta2 * w * v,
                        b,
                        x0,
                        max_iter=40,
                        tol=1e-4,
                    )[0]

                mu = solve(rhs, mu)
                c = eta2 / (diag + eta2 * w)
                draws = []
                for _ in range(samples if step == 2 else 0):
                    e1 = rng.standard_normal(y.shape)
                    e2 = rng.standard_normal(A.shape)
                    b_s = A.adjoint(A.embed(y + np.sqrt(eta2) * e1)) + eta2 * np.sqrt(w) * e2
                    draws.append(solve(b_s, mu))
                if draws:
                    c = np.mean([(x_s - mu) ** 2 for x_s in draws], axis=0)
            mus[i] = mu
            # M-step rows: a random subset of the observed pixels (enlarged coordinates)
            h, wd = y.shape
            n = min(ROWS, h * wd)
            flat = rng.choice(h * wd, size=n, replace=False)
            py, px = flat // wd + r, flat % wd + r
            rows = (py[:, None] - taps[0][None, :], px[:, None] - taps[1][None, :])
            X = mu.astype(np.float32)[rows]
            s = (h * wd) / n
            if samples:
                for x_s in draws:
                    Xs = x_s.astype(np.float32)[rows]
                    C += (s / samples) * (Xs.T @ Xs).astype(np.float64)
            else:
                C += s * (X.T @ X).astype(np.float64)
                C += float(c[r:-r, r:-r].sum()) * np.eye(len(C))
            d += s * (X.T @ y.ravel()[flat].astype(np.float32)).astype(np.float64)
        kv, _ = nonneg_lasso_gram(C, d, x0=k.ravel())
        if kv.sum() <= 0:
            break
        k = (kv / kv.sum()).reshape(k.shape)
    return k


def em_coarse_to_fine(
    blurred, radius: int, gsm, eta: float, iterations: int, n_scales: int, truth=None
):
    """EM from scratch, coarse to fine (Levin et al. 2011's schedule), as an alternative start.

    Scales ``(1/sqrt 2)^i``, ``i = n_scales - 1 .. 0``; at the coarsest a
    3x3 kernel with a Gaussian bump (sigma 0.5 px), then at each scale
    ``iterations`` EM updates, the kernel enlarged to the next scale's
    radius (area-resized, normalised), the noise ``eta`` times the scale.
    With the ``truth`` kernel, print per scale ``sum k^2`` before and after
    the updates, from the estimate and from the truth resized to the scale.
    """
    h, w = blurred.shape
    k = None
    for i in range(n_scales - 1, -1, -1):
        s = 2.0 ** (-i / 2)
        r = max(1, round(radius * s))
        size = 2 * r + 1
        if k is None:
            yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
            k = np.exp(-(yy**2 + xx**2) / (2 * 0.5**2))
        else:
            k = cv2.resize(k, (size, size), interpolation=cv2.INTER_LINEAR).clip(0, None)
        k = k / k.sum()
        b = cv2.resize(blurred, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        k0 = k
        k = em_kernel(b, k, gsm, eta * s, iterations, np.random.default_rng(i))
        if truth is not None:
            kt = cv2.resize(truth, (size, size), interpolation=cv2.INTER_AREA)
            kt /= kt.sum()
            kte = em_kernel(b, kt, gsm, eta * s, iterations, np.random.default_rng(i))
            print(
                f"  scale {s:.3f} ({size}x{size}): sum k^2 {np.sum(k0**2):.3f} -> "
                f"{np.sum(k**2):.3f}; from the truth {np.sum(kt**2):.3f} -> {np.sum(kte**2):.3f}",
                flush=True,
            )
    return k


def centroid(k: np.ndarray) -> np.ndarray:
    r = k.shape[0] // 2
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.array([(k * yy).sum(), (k * xx).sum()]) / k.sum()


def score(blurred: np.ndarray, k: np.ndarray, sharp: np.ndarray):
    """IRLS with ``k``, moved to the kernel's centroid: plain, aligned PSNR and the best shift."""
    x = irls_deconvolve(blurred, k)
    x = ndimage.shift(x, -centroid(k), order=3, mode="nearest")
    b = BORDER
    e, s = x[b:-b, b:-b], sharp[b:-b, b:-b]
    return psnr(e, s), psnr_aligned(e, s), align_translation(e, s)[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", default="motorcycle,astronaut,coffee")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--iterations", type=int, default=15)
    p.add_argument("--eta-scale", type=float, default=1.0)
    p.add_argument("--c2f", type=int, default=0, metavar="N", help="EM from scratch, N scales")
    p.add_argument("--trace", action="store_true", help="--c2f: sum k^2 per scale")
    p.add_argument("--samples", type=int, default=0, help="Monte-Carlo EM with this many draws")
    p.add_argument(
        "--oracle-prior", action="store_true", help="the GSM fitted on each pair's sharp left view"
    )
    args = p.parse_args(argv)
    gsm = fit_gsm()
    print("GSM weights", np.round(gsm[0], 3), "std", np.round(np.sqrt(gsm[1]), 4), flush=True)
    eta = args.eta_scale / 255.0
    for name in args.pairs.split(","):
        left, right, rig, _ = make_pair(name, (370, 250))
        lens = rig.narrow
        sharp = grey(left).astype(np.float64)
        if args.oracle_prior:
            gsm = fit_gsm(sharp)
            print(name, "GSM std", np.round(np.sqrt(gsm[1]), 4), flush=True)
        for seed in [int(s) for s in args.seeds.split(",")]:
            k_true = shake_kernel(rig, BLUR_PX, seed)
            r = k_true.shape[0] // 2
            rng = np.random.default_rng(seed)
            bl, br = blur(left, k_true, rng), blur(right, k_true, rng)
            res = deblur(bl, br, rig, settings=Settings(max_blur_px=2 * BLUR_PX, seed=seed))
            inf = np.full(lens.shape, np.inf, np.float32)
            centre = np.array([[lens.width // 2, lens.height // 2]])
            op = LensBlur(lens, inf, res.poses, res.mdf_narrow, np.zeros(3))
            k_dl = op.psf(centre, r)[0].astype(np.float64)
            k_dl /= k_dl.sum()
            b = grey(bl).astype(np.float64)
            t = time.perf_counter()
            k_em = em_kernel(
                b, k_dl, gsm, eta, args.iterations, np.random.default_rng(0), args.samples
            )
            t_em = time.perf_counter() - t
            k_emt = em_kernel(
                b, k_true, gsm, eta, args.iterations, np.random.default_rng(0), args.samples
            )
            parts = [f"{name} seed {seed}"]
            kernels = {"true": k_true, "dl-bmd": k_dl, "em": k_em, "em@truth": k_emt}
            if args.c2f:
                kernels["em-c2f"] = em_coarse_to_fine(
                    b,
                    r,
                    gsm,
                    eta,
                    max(3, args.iterations // 2),
                    args.c2f,
                    truth=k_true if args.trace else None,
                )
            for label, k in kernels.items():
                pl, al, sh = score(b, k, sharp)
                err = np.abs(k - k_true).sum()
                parts.append(
                    f"{label} {pl:.2f}/{al:.2f} shift ({sh[0]:+.2f}, {sh[1]:+.2f}) L1 {err:.2f} "
                    f"|k|^2 {np.sum(k**2):.4f}"
                )
            print("; ".join(parts) + f"; EM {t_em:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
