"""The two-view cross-relation: a uniform two-window prototype and unconstrained probes.

Two views of one scene blurred by different kernels, ``y_n = k_n * x`` and
``y_w = k_w * x``, satisfy the cross-relation ``k_w * y_n - k_n * y_w = 0``
(Harikumar & Bresler 1999; Sroubek & Flusser 2005): a condition on the
kernels alone, with the latent image eliminated. With white noise of
variance ``s^2`` on both views, the expected Gram matrix of the relation is
the noise-free one plus ``s^2`` times a known matrix, so its energy with that
term subtracted ("debiased") is zero at the true pair in expectation: the
estimator item 1 of issue 21 asks for, but blind to a blur common to both
kernels (``(k_n * g, k_w * g)`` satisfies it too).

Setup (no pose machinery): a bundled photo (``skimage.data``) as a
fronto-parallel plane seen by the narrow-narrow rig of
``benchmarks/bench_real_pairs.py``, at the depth that makes its disparity
exactly 32 px (so that the views register without resampling); one shake
trajectory (seed ``--seeds``) scaled to 15 px on the narrow lens over
``0-50 ms``; the wide lens exposed ``33-106 ms`` (the windows of the
unconstrained protocol's seed-0 draw). Each view is blurred by its window's
PSF at the image centre, noise 1/255, 8 bits. DL-BMD runs on the pair with
these windows (the default settings, grid ``2 x 15`` px).

Table 1, the debiased cross-relation energy (per row, x 1e6) of candidate
kernel pairs, on gradients of a second noisy draw of both views: the
truth; the truth with the wide kernel moved by a pixel; a 3x3 box common to
both; Gaussian blobs of the same means and covariances; DL-BMD's pair (and
with its best relative integer shift). Table 2, the wide kernel alone:
IRLS deconvolution (Levin et al. 2007, :func:`dualdeblur.baselines.irls_deconvolve`)
of the wide view with the truth, DL-BMD's kernel, a least-squares refit
on DL-BMD's wide latent image, one on DL-BMD's narrow latent image (moved
by the disparity), and the cross-relation given DL-BMD's narrow kernel
(debiased and raw); grey PSNR in the narrow frame (8 px border) at the
kernel's own position and after the best translation.

``--captures scene:seed,...`` asks the first question on the unconstrained
protocol instead (narrow-wide, ``dualdeblur.bench.make_capture``, 370x250),
with the pose MDFs: the relation ``B_n[w_w] y_n - B_n[w_n] y_w->n`` in
the narrow frame, the narrow lens's blur standing for both (rotations move
the narrow view alike whichever lens was open), ``y_w->n`` the wide blurred
image warped through a narrow depth map and ``y_n`` passed through the same
resampling there and back (the wide view's coarser sampling). Its energy per
pixel (x 1e6, gradients, 8 px border, the noise term by 4 Monte-Carlo
draws at the simulator's noise subtracted) for the true MDFs (true COR) and
DL-BMD's (COR 0), crossed, and the truth with the wide MDF one pixel off
and at the tilt/pan shift (whole narrow pixels) that fits best;
each with the true depth and with DL-BMD's.

``--ridge`` (with ``--captures``): the relation with the true MDFs over a
constant disparity offset added to DL-BMD's depth (whole narrow pixels,
-6 to +6) and a pan of the wide MDF (-10 to +10 px): the two move the
wide view alike but for ``1 + x^2 / f^2`` towards the edges. Its minimum
against DL-BMD's median disparity error.

``--cor`` (with ``--captures``): the relation's raw energy with the true
MDFs and the true depth (``--blind``: DL-BMD's) at the true COR, at the
optical centre and at the truth moved 10 cm along each axis, and the
truth's rank among them. ``--refit``: a profile instead, DL-BMD rerun
with the COR held at each candidate (its COR step is off) and the
relation's debiased energy (2 noise draws) of its MDFs and depth there.

Usage::

    python benchmarks/bench_cross_relation.py [--photos coffee,astronaut] [--seeds 0,1,2]
    python benchmarks/bench_cross_relation.py --captures motorcycle:0,layers-coffee:1
        [--ridge | --cor [--blind | --refit]]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import ndimage

from dualdeblur.baselines import irls_deconvolve
from dualdeblur.bench import make_capture
from dualdeblur.bench.harness import pipeline_method
from dualdeblur.blur import LensBlur
from dualdeblur.colour import grey
from dualdeblur.data import load_scene
from dualdeblur.metrics import psnr, psnr_aligned
from dualdeblur.pipeline import Settings, deblur
from dualdeblur.solve.mdf import nonneg_lasso_gram
from dualdeblur.trajectory import scale_to_blur, shake_trajectory

sys.path.insert(0, str(Path(__file__).parent))
import bench_real_pairs  # noqa: E402

WINDOWS = {"narrow": (0.0, 0.050), "wide": (0.033, 0.106)}
BLUR_PX = 15.0
DISPARITY = 32  # px: wide(u) = narrow(u + 32)
RADIUS = 30  # PSF arrays are (61, 61), centre = pose 0
ROWS = 30000
BORDER = 8
NOISE = 1.0 / 255.0
#: per-pixel variance of noise + 8-bit rounding
VARIANCE = NOISE**2 + (1.0 / 255.0) ** 2 / 12.0


def plane_depth(rig) -> float:
    """The plane's depth that makes the wide view the narrow one moved by DISPARITY px."""
    f = rig.narrow.focal_px
    dc = rig.wide.K[0, 2] - rig.narrow.K[0, 2]
    return f * rig.baseline[0] / (DISPARITY + dc)


def centre_psf(lens, poses, weights) -> np.ndarray:
    op = LensBlur(lens, np.full(lens.shape, np.inf, np.float32), poses, weights, np.zeros(3))
    k = op.psf(np.array([[lens.width // 2, lens.height // 2]]), RADIUS)[0].astype(np.float64)
    return k / k.sum()


def gradients(y: np.ndarray) -> list[np.ndarray]:
    return [np.diff(y, axis=1)[:-1], np.diff(y, axis=0)[:, :-1]]


def windows(y: np.ndarray, box, picks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of the 'valid' convolution matrix of ``y`` for a kernel inside ``box``.

    Returns the rows (picked windows, flipped) and the (row, col) of the
    output pixel each one predicts.
    """
    (r0, r1), (c0, c1) = box
    s = (r1 - r0, c1 - c0)
    win = sliding_window_view(y, s)[..., ::-1, ::-1]
    qi, qj = np.unravel_index(picks, win.shape[:2])
    rows = win.reshape(-1, s[0] * s[1])[picks]
    return rows, qi + s[0] - 1 + r0 - RADIUS, qj + s[1] - 1 + c0 - RADIUS


def _picks(shape, box, rng) -> np.ndarray:
    s = (box[0][1] - box[0][0], box[1][1] - box[1][0])
    n = (shape[0] - s[0] + 1) * (shape[1] - s[1] + 1)
    return rng.choice(n, size=min(ROWS, n), replace=False)


def data_gram(latent, blurred, box, rng, cols_from: int = 0):
    """``P^T P`` and ``P^T y`` of ``grad y = k * grad x`` (output columns >= cols_from)."""
    G, d = 0.0, 0.0
    for gx, gy in zip(gradients(latent), gradients(blurred), strict=True):
        P, pi, pj = windows(gx, box, _picks(gx.shape, box, rng))
        ok = (pi >= 0) & (pi < gy.shape[0]) & (pj >= cols_from) & (pj < gy.shape[1])
        G = G + P[ok].T @ P[ok]
        d = d + P[ok].T @ gy[pi[ok], pj[ok]]
    return G, d


def relation_gram(y_n, y_w, box, rng):
    """``M^T M`` of ``k_w * y_n - k_n * y_w`` on gradients (``v = [k_n; k_w]``), rows per axis."""
    G, rows = 0.0, 0
    for a, b in zip(gradients(y_n), gradients(y_w), strict=True):
        picks = _picks(a.shape, box, rng)
        M = np.concatenate([-windows(b, box, picks)[0], windows(a, box, picks)[0]], axis=1)
        G, rows = G + M.T @ M, len(picks)
    return G, rows


def gradient_noise(shape) -> np.ndarray:
    """``E[P^T P] / (s^2 rows)`` of white noise through both forward differences, summed."""
    ii, jj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    di = ii.ravel()[:, None] - ii.ravel()[None, :]
    dj = jj.ravel()[:, None] - jj.ravel()[None, :]
    same = (di == 0) & (dj == 0)
    return 4.0 * same - ((di == 0) & (np.abs(dj) == 1)) - ((dj == 0) & (np.abs(di) == 1))


def gauss_like(k: np.ndarray) -> np.ndarray:
    """A Gaussian of ``k``'s mean and covariance."""
    ii, jj = np.mgrid[0 : k.shape[0], 0 : k.shape[1]]
    d = np.stack([ii - (k * ii).sum(), jj - (k * jj).sum()], axis=-1)
    C = np.einsum("hwi,hwj,hw->ij", d, d, k) + 1e-6 * np.eye(2)
    g = np.exp(-0.5 * np.einsum("hwi,ij,hwj->hw", d, np.linalg.inv(C), d))
    return g / g.sum()


def to_narrow(img: np.ndarray) -> np.ndarray:
    out = np.zeros_like(img)
    out[:, DISPARITY:] = img[:, :-DISPARITY]
    return out


def wide_scores(y_w, k, sharp_n) -> tuple[float, float]:
    """IRLS of the wide view with ``k``, in the narrow frame: plain and aligned PSNR."""
    x = to_narrow(irls_deconvolve(y_w, k))
    b = BORDER
    e, s = x[b:-b, b + DISPARITY : -b], sharp_n[b:-b, b + DISPARITY : -b]
    return psnr(e, s), psnr_aligned(e, s)


def embed(v: np.ndarray, box) -> np.ndarray:
    k = np.zeros((2 * RADIUS + 1, 2 * RADIUS + 1))
    k[box[0][0] : box[0][1], box[1][0] : box[1][1]] = v.reshape(
        box[0][1] - box[0][0], box[1][1] - box[1][0]
    )
    return k / k.sum()


def nnls(G, d) -> np.ndarray:
    n = len(d)
    return nonneg_lasso_gram(G + 1e-4 * np.trace(G) / n * np.eye(n), d, max_iter=5000)[0]


def run(photo: str, seed: int) -> None:
    left, _, rig, _ = bench_real_pairs.make_pair(photo, (370, 250))
    bench_real_pairs.PLANE_DEPTH_M = plane_depth(rig)
    left, right, rig, _ = bench_real_pairs.make_pair(photo, (370, 250))
    rig = replace(
        rig,
        narrow=replace(rig.narrow, exposure=WINDOWS["narrow"]),
        wide=replace(rig.wide, exposure=WINDOWS["wide"]),
    )
    traj = shake_trajectory(WINDOWS["wide"][1], rng=seed)
    traj = scale_to_blur(traj, WINDOWS["narrow"], rig.narrow, BLUR_PX).centred(WINDOWS["narrow"])
    k_n = centre_psf(rig.narrow, *traj.poses_in(WINDOWS["narrow"]))
    k_w = centre_psf(rig.wide, *traj.poses_in(WINDOWS["wide"]))
    rng = np.random.default_rng(seed)
    b_n, b_w = bench_real_pairs.blur(left, k_n, rng), bench_real_pairs.blur(right, k_w, rng)
    res = deblur(b_n, b_w, rig, settings=Settings(max_blur_px=2 * BLUR_PX, seed=seed))
    e_n = centre_psf(rig.narrow, res.poses, res.mdf_narrow)
    e_w = centre_psf(rig.wide, res.poses, res.mdf_wide)
    sharp = grey(left).astype(np.float64)
    y_n, y_w = grey(b_n).astype(np.float64), grey(b_w).astype(np.float64)

    on = np.zeros_like(k_n, bool)
    for k in (k_n, k_w, e_n, e_w):
        on |= k > 1e-3 * k.max()
    rr, cc = np.nonzero(on)
    box = (
        (max(rr.min() - 5, 0), min(rr.max() + 6, 2 * RADIUS + 1)),
        (max(cc.min() - 5, 0), min(cc.max() + 6, 2 * RADIUS + 1)),
    )
    shape = (box[0][1] - box[0][0], box[1][1] - box[1][0])
    n = shape[0] * shape[1]
    R = gradient_noise(shape)

    def cut(k):
        return k[box[0][0] : box[0][1], box[1][0] : box[1][1]].ravel()

    # table 1 on a second draw of both views, registered by the disparity
    draw = np.random.default_rng(1000 + seed)
    y2_n = bench_real_pairs.blur(left, k_n, draw)
    y2_w = to_narrow(bench_real_pairs.blur(right, k_w, draw))
    G, rows = relation_gram(
        grey(y2_n)[:, DISPARITY + 1 :].astype(np.float64),
        grey(y2_w)[:, DISPARITY + 1 :].astype(np.float64),
        box,
        np.random.default_rng(7),
    )
    G_deb = G.copy()
    G_deb[:n, :n] -= VARIANCE * rows * R
    G_deb[n:, n:] -= VARIANCE * rows * R

    def energy(a, b):
        v = np.concatenate([cut(a), cut(b)])
        return float(v @ G_deb @ v) / (2 * rows) * 1e6

    box3 = np.ones((3, 3)) / 9.0
    best = min(
        (energy(e_n, np.roll(e_w, (i, j), axis=(0, 1))), (i, j))
        for i in range(-4, 5)
        for j in range(-4, 5)
    )
    print(f"{photo} seed {seed}: debiased cross-relation energy (x1e6 per row)")
    for label, (a, b) in {
        "truth": (k_n, k_w),
        "wide kernel 1 px right": (k_n, np.roll(k_w, 1, axis=1)),
        "wide kernel 1 px down": (k_n, np.roll(k_w, 1, axis=0)),
        "common 3x3 box": (ndimage.convolve(k_n, box3), ndimage.convolve(k_w, box3)),
        "Gaussian blobs": (gauss_like(k_n), gauss_like(k_w)),
        "DL-BMD": (e_n, e_w),
        "true narrow, DL-BMD wide": (k_n, e_w),
        "DL-BMD narrow, true wide": (e_n, k_w),
    }.items():
        print(f"  {label:26s} {energy(a, b):8.3f}")
    print(f"  {'DL-BMD, best rel. shift':26s} {best[0]:8.3f} at {best[1]} px (row, col)")

    # table 2: the wide kernel
    cands = {"truth": k_w, "DL-BMD": e_w}
    Gw, dw = data_gram(grey(res.wide).astype(np.float64), y_w, box, np.random.default_rng(3))
    cands["refit on own latent"] = embed(nnls(Gw, dw), box)
    x_n = np.zeros_like(sharp)
    x_n[:, :-DISPARITY] = grey(res.narrow)[:, DISPARITY:]  # narrow latent in the wide frame
    Gx, dx = data_gram(x_n, y_w, box, np.random.default_rng(3))  # its right strip is empty
    cands["refit on narrow latent"] = embed(nnls(Gx, dx), box)
    y_w_n = to_narrow(y_w)
    Gr, rows = relation_gram(
        y_n[:, DISPARITY + 1 :], y_w_n[:, DISPARITY + 1 :], box, np.random.default_rng(11)
    )
    cross = -Gr[n:, :n] @ cut(e_n)
    cands["relation | DL-BMD narrow"] = embed(nnls(Gr[n:, n:] - VARIANCE * rows * R, cross), box)
    cands["  same, raw (no debias)"] = embed(nnls(Gr[n:, n:], cross), box)
    print(f"{photo} seed {seed}: the wide view through IRLS, PSNR plain / aligned (dB)")
    for label, k in cands.items():
        pl, al = wide_scores(y_w, k, sharp)
        print(f"  {label:26s} {pl:6.2f} / {al:6.2f}   L1 to truth {np.abs(k - k_w).sum():.2f}")
    sys.stdout.flush()


def warp_across(image, depth_target, rig, source: str) -> np.ndarray:
    """One lens's image on the other lens's grid through the other's depth (parallel lenses).

    Target pixel ``y`` of depth ``Z`` is ``X = Z K_t^-1 y``; the narrow frame
    is the wide one plus the baseline ``b``. A source of the longer focal
    length is low-passed first (sigma ``0.5 sqrt(s^2 - 1)``, as
    ``solve.depth.warp_wide_to_narrow``). Bilinear, replicated border.
    """
    src, dst = (rig.narrow, rig.wide) if source == "narrow" else (rig.wide, rig.narrow)
    img = np.asarray(image, np.float32)
    s = src.focal_px / dst.focal_px
    if s > 1.01:
        img = cv2.GaussianBlur(img, (0, 0), 0.5 * np.sqrt(s * s - 1.0))
    ys, xs = np.mgrid[0 : dst.height, 0 : dst.width].astype(np.float64)
    rays = np.stack([xs, ys, np.ones_like(xs)], axis=-1) @ np.linalg.inv(dst.K).T
    inv_z = 1.0 / np.asarray(depth_target, np.float64)
    b = np.asarray(rig.baseline, np.float64) * (1.0 if source == "narrow" else -1.0)
    p = (rays + inv_z[..., None] * b) @ src.K.T
    u, v = (p[..., 0] / p[..., 2]).astype(np.float32), (p[..., 1] / p[..., 2]).astype(np.float32)
    return cv2.remap(img, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def unconstrained_capture(scene: str, seed: int):
    """A narrow-wide capture of the unconstrained protocol at 370x250 (parallel lenses)."""
    cap = make_capture(
        load_scene(scene),
        config="narrow-wide",
        seed=seed,
        size=(370, 250),
        protocol="unconstrained",
    )
    if np.any(cap.rig.rotation):
        raise ValueError("the relation's warp here is for parallel lenses")
    return cap


def relation_views(y_n, y_w, z_n, z_w, rig) -> tuple[np.ndarray, np.ndarray]:
    """The narrow view through the wide sampling and back; the wide view in the narrow frame."""
    there = warp_across(y_n, z_w, rig, "narrow")
    return warp_across(there, z_n, rig, "wide"), warp_across(y_w, z_n, rig, "wide")


def relation_energy(op_w, op_n, views) -> float:
    """Mean squared gradient of ``B_n[w_w] y_n - B_n[w_n] y_w->n`` per pixel (8 px border)."""
    res = op_w.forward(views[0]) - op_n.forward(views[1])
    g = gradients(res.astype(np.float64))
    return sum(float(np.mean(x[BORDER:-BORDER, BORDER:-BORDER] ** 2)) for x in g)


def candidate_cors(true_cor) -> dict[str, np.ndarray]:
    """The true COR, the optical centre and the truth moved 10 cm along each axis."""
    cands = {"truth": true_cor, "origin": np.zeros(3)}
    for axis, name in enumerate("xyz"):
        for sign in (-1, 1):
            cands[f"{name}{10 * sign:+d} cm"] = true_cor + 0.1 * sign * np.eye(3)[axis]
    return cands


def print_ranking(head: str, energies: dict[str, float]) -> None:
    order = sorted(energies, key=energies.get)
    print(
        head
        + "; ".join(f"{k} {v:.1f}" for k, v in energies.items())
        + f"; the truth ranks {order.index('truth') + 1} of {len(order)}",
        flush=True,
    )


def protocol_energies(scene: str, seed: int) -> None:
    cap = unconstrained_capture(scene, seed)
    t, rig = cap.truth, cap.rig
    est = pipeline_method()(cap, Settings(seed=seed))
    y_n, y_w = grey(cap.narrow), grey(cap.wide)
    sigma = cap.truth.info["noise_sigma_255"] / 255.0  # make_capture does not quantise
    rng = np.random.default_rng(seed)
    noise = [
        (rng.standard_normal(y_n.shape) * sigma, rng.standard_normal(y_w.shape) * sigma)
        for _ in range(4)
    ]
    rigs = {"truth": rig.with_cor(t.cor), "dl-bmd": rig.with_cor(np.zeros(3))}
    # (rig, poses, MDF) of each lens's blur, by source
    blurs = {
        "truth": {"narrow": (t.poses, t.mdf_narrow), "wide": (t.poses, t.mdf_wide)},
        "dl-bmd": {
            "narrow": (est.extra["poses"], est.extra["mdf_narrow"]),
            "wide": (est.extra["poses"], est.extra["mdf_wide"]),
        },
    }
    depths = {
        "true depth": (t.depth_narrow, t.depth_wide),
        "DL-BMD depth": (est.depth_narrow, est.depth_wide),
    }

    def energy(z_n, pair_n, pair_w, views):
        (r_n, p_n, w_n), (r_w, p_w, w_w) = pair_n, pair_w
        op_w = LensBlur.from_rig(rigs[r_w], "narrow", z_n, p_w, w_w)  # the wide MDF
        op_n = LensBlur.from_rig(rigs[r_n], "narrow", z_n, p_n, w_n)
        return relation_energy(op_w, op_n, views)

    def blur(source, lens, shift=0.0):
        poses, w = blurs[source][lens]
        return (source, poses + shift, w)

    step = np.array([1.0, 1.0, 0.0]) / rig.narrow.focal_px  # tilt, pan of one narrow pixel
    rows = {
        "truth": (blur("truth", "narrow"), blur("truth", "wide")),
        "DL-BMD": (blur("dl-bmd", "narrow"), blur("dl-bmd", "wide")),
        "true narrow, DL-BMD wide": (blur("truth", "narrow"), blur("dl-bmd", "wide")),
        "DL-BMD narrow, true wide": (blur("dl-bmd", "narrow"), blur("truth", "wide")),
        "truth, wide 1 px off": (
            blur("truth", "narrow"),
            blur("truth", "wide", step * np.array([0, 1, 0])),
        ),
    }
    print(f"{scene} seed {seed}: the relation's energy per pixel (x1e6), debiased", flush=True)
    for dlabel, (z_n, z_w) in depths.items():
        views = relation_views(y_n, y_w, z_n, z_w, rig)
        noise_views = [relation_views(a, c, z_n, z_w, rig) for a, c in noise]
        parts = []
        for label, (pn, pw) in rows.items():
            e = energy(z_n, pn, pw, views)
            e0 = np.mean([energy(z_n, pn, pw, v) for v in noise_views])
            parts.append(f"{label} {1e6 * (e - e0):.2f}")
            if label == "truth":
                # the noise term does not depend on a common shift of the wide poses
                best = min(
                    (
                        energy(z_n, pn, (pw[0], pw[1] + step * np.array([i, j, 0]), pw[2]), views),
                        i,
                        j,
                    )
                    for i in range(-3, 4)
                    for j in range(-6, 7)
                )
                parts.append(
                    f"truth, wide at its best shift ({best[1]:+d}, {best[2]:+d}) px "
                    f"{1e6 * (best[0] - e0):.2f}"
                )
        print(f"  {dlabel}: " + "; ".join(parts), flush=True)


def offset_ridge(scene: str, seed: int) -> None:
    """The relation (true MDFs, true COR) over a disparity offset of DL-BMD's depth and a pan.

    A constant inverse-depth offset and a pan of the wide MDF move the wide
    view alike near the centre, and differently towards the edges
    (``1 + x^2 / f^2``); does the relation's minimum over both put the depth
    back where the truth is?
    """
    cap = unconstrained_capture(scene, seed)
    t, rig = cap.truth, cap.rig
    est = pipeline_method()(cap, Settings(seed=seed))
    f, base = rig.narrow.focal_px, rig.baseline[0]
    z_n, z_w = (np.asarray(z, np.float64) for z in (est.depth_narrow, est.depth_wide))
    off = float(np.nanmedian(1.0 / z_n - 1.0 / t.depth_narrow)) * f * base
    y_n, y_w = grey(cap.narrow), grey(cap.wide)
    rt = rig.with_cor(t.cor)
    rows = []
    for dpx in range(-6, 7):
        dinv = dpx / (f * base)
        zn2 = 1.0 / np.clip(1.0 / z_n - dinv, 1e-3, None)
        zw2 = 1.0 / np.clip(1.0 / z_w - dinv, 1e-3, None)
        views = relation_views(y_n, y_w, zn2, zw2, rig)
        op_n = LensBlur.from_rig(rt, "narrow", zn2, t.poses, t.mdf_narrow)
        best = (np.inf, 0)
        for pan in range(-10, 11):
            op_w = LensBlur.from_rig(rt, "narrow", zn2, t.poses + [0, pan / f, 0], t.mdf_wide)
            best = min(best, (relation_energy(op_w, op_n, views), pan))
        rows.append((best[0], dpx, best[1]))
    e_min, d_min, p_min = min(rows)
    line = "; ".join(f"{d:+d}: {1e6 * e:.1f} (pan {p:+d})" for e, d, p in rows)
    print(
        f"{scene} seed {seed}: DL-BMD's depth is off by {off:+.2f} px of disparity; "
        f"the relation's minimum is at {d_min:+d} px (pan {p_min:+d} px). Raw energy x1e6 "
        f"by offset: {line}",
        flush=True,
    )


def cor_profile(scene: str, seed: int, blind: bool = False) -> None:
    """The relation's raw energy over candidate CORs: true MDFs and depth, or DL-BMD's."""
    cap = unconstrained_capture(scene, seed)
    t, rig = cap.truth, cap.rig
    z_n, z_w = (np.asarray(z, np.float64) for z in (t.depth_narrow, t.depth_wide))
    poses, w_n, w_w = t.poses, t.mdf_narrow, t.mdf_wide
    if blind:
        est = pipeline_method()(cap, Settings(seed=seed))
        z_n, z_w = (np.asarray(z, np.float64) for z in (est.depth_narrow, est.depth_wide))
        poses, w_n, w_w = (est.extra[k] for k in ("poses", "mdf_narrow", "mdf_wide"))
    views = relation_views(grey(cap.narrow), grey(cap.wide), z_n, z_w, rig)
    energies = {}
    for label, cor in candidate_cors(t.cor).items():
        r = rig.with_cor(cor)
        op_w = LensBlur.from_rig(r, "narrow", z_n, poses, w_w)
        op_n = LensBlur.from_rig(r, "narrow", z_n, poses, w_n)
        energies[label] = 1e6 * relation_energy(op_w, op_n, views)
    print_ranking(f"{scene} seed {seed} (COR {np.round(t.cor, 2)} m): ", energies)


def cor_profile_refit(scene: str, seed: int) -> None:
    """The relation's debiased energy, DL-BMD rerun with the COR held at each candidate."""
    cap = unconstrained_capture(scene, seed)
    t, rig = cap.truth, cap.rig
    sigma = t.info["noise_sigma_255"] / 255.0
    rng = np.random.default_rng(seed)
    noise = [
        (rng.standard_normal(cap.narrow.shape[:2]), rng.standard_normal(cap.wide.shape[:2]))
        for _ in range(2)
    ]
    energies = {}
    for label, cor in candidate_cors(t.cor).items():
        r = rig.with_cor(cor)
        res = deblur(cap.narrow, cap.wide, r, settings=Settings(seed=seed))
        z_n, z_w = (np.asarray(z, np.float64) for z in (res.depth_narrow, res.depth_wide))
        op_w = LensBlur.from_rig(r, "narrow", z_n, res.poses, res.mdf_wide)
        op_n = LensBlur.from_rig(r, "narrow", z_n, res.poses, res.mdf_narrow)

        def energy(a, c, op_w=op_w, op_n=op_n, z_n=z_n, z_w=z_w):
            return relation_energy(op_w, op_n, relation_views(a, c, z_n, z_w, rig))

        e = energy(grey(cap.narrow), grey(cap.wide))
        e0 = np.mean(
            [
                energy((a * sigma).astype(np.float32), (c * sigma).astype(np.float32))
                for a, c in noise
            ]
        )
        energies[label] = 1e6 * (e - e0)
    print_ranking(
        f"{scene} seed {seed} (COR {np.round(t.cor, 2)} m), DL-BMD refitted at each COR: ",
        energies,
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--photos", default="coffee,astronaut")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--captures", default="", help="scene:seed,... of the unconstrained protocol")
    p.add_argument("--ridge", action="store_true", help="with --captures: the offset/pan ridge")
    p.add_argument("--cor", action="store_true", help="with --captures: the energy over CORs")
    p.add_argument("--blind", action="store_true", help="with --cor: DL-BMD's MDFs and depth")
    p.add_argument(
        "--refit", action="store_true", help="with --cor: DL-BMD rerun at each candidate COR"
    )
    args = p.parse_args(argv)
    if args.captures:
        for item in args.captures.split(","):
            scene, seed = item.split(":")
            if args.cor and args.refit:
                cor_profile_refit(scene, int(seed))
            elif args.cor:
                cor_profile(scene, int(seed), blind=args.blind)
            else:
                (offset_ridge if args.ridge else protocol_energies)(scene, int(seed))
        return 0
    for photo in args.photos.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            run(photo, seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
