"""The blind MDF/latent alternation at one scale, with the truth as yardstick.

    python benchmarks/mdf_fixed_point.py CAPTURE_DIR '{"si": 5, "all": true, "iters": 6}'

True depth and COR; one lens (``lens``, default narrow) at scale index ``si``
(5 = coarsest of the default scale space). Each line: the MDF quality after
the MDF step (true sharp image reblurred with the estimate, PSNR against the
blurred input; second number after moving the estimate's mean pose onto the
truth's), the latent PSNR after the TV step, and the MDF support. Keys:
``init`` (shock | blurred | true latent start), ``init_mdf`` ("true": start at
the gridded truth MDF), ``all`` (uniform pixels instead of strongest-gradient
ones), ``keep`` (share of latent gradients kept), ``predict`` (shock-filter the
latent for the MDF step), ``shock_it``, ``tv``, ``tvdecay``, ``admm``, ``l0``,
``gamma`` (Tikhonov on the MDF, relative), ``simplex``, ``thr``, ``maxblur``,
``roll``. A development tool behind the figures in docs/mdf.md.
"""

import json
import sys

import cv2
import numpy as np

from dualdeblur import pipeline as P
from dualdeblur.blur import LensBlur, WarpAdjoint
from dualdeblur.metrics import psnr
from dualdeblur.poses import pose_grid, splat_to_grid
from dualdeblur.solve.latent import l0_deblur, shock_filter, tv_deblur
from dualdeblur.solve.mdf import mdf_system, nonneg_lasso_gram
from dualdeblur.synth import read_capture

cfg = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
cap = read_capture(sys.argv[1])
t = cap.truth
si = cfg.get("si", 5)
sc = (1 / np.sqrt(2)) ** (si - 1)
k = cfg.get("lens", "narrow")
rig = cap.rig.scaled(sc)
lens = rig.lens(k)
S = P._resize(getattr(t, k), lens).mean(2)
B = P._resize(getattr(cap, k), lens).mean(2)
D = cv2.resize(getattr(t, "depth_" + k), lens.shape[::-1], interpolation=cv2.INTER_NEAREST)
grid = pose_grid(
    cap.rig,
    cfg.get("maxblur", 30),
    scale=sc,
    max_roll_px=cfg.get("roll", cfg.get("maxblur", 30) / 4),
)
TM = getattr(t, "mdf_" + k)
TC = (TM[:, None] * t.poses).sum(0)


def Q(w):
    keep = w > 0
    op = LensBlur.from_rig(rig, k, D, grid.poses[keep], w[keep])
    c = (w[keep, None] * grid.poses[keep]).sum(0)
    op2 = LensBlur.from_rig(rig, k, D, grid.poses[keep] - c + TC, w[keep])
    return (
        round(psnr(op.forward(S), B, border=4), 2),
        round(psnr(op2.forward(S), B, border=4), 2),
    )


op0 = LensBlur.from_rig(rig, k, D, grid.poses, grid.delta(), cache_maps=False)
L = {"shock": shock_filter(B), "blurred": B.copy(), "true": S.copy()}[cfg.get("init", "shock")]
w = grid.delta()
if cfg.get("init_mdf") == "true":
    w = splat_to_grid(t.poses, getattr(t, "mdf_" + k), grid)
    w = w / w.sum()
    print("gridded truth Q", Q(w))
    keep = w > 0
    op = LensBlur.from_rig(rig, k, D, grid.poses[keep], w[keep], cache_maps=True)
    L = np.clip(
        tv_deblur(
            WarpAdjoint(op),
            B,
            tv_weight=cfg.get("tv", 0.02),
            x0=B,
            max_iter=cfg.get("admm", 10),
            cg_iter=2,
        ),
        0,
        1,
    ).astype(np.float32)
    print("latent from truth", round(psnr(L, S, border=4), 2))
for it in range(cfg.get("iters", 8)):
    P_ = (
        shock_filter(L, iterations=cfg.get("shock_it", 5), sigma=cfg.get("shock_sigma", 0.7))
        if cfg.get("predict", True)
        else L
    )
    C, d, info = mdf_system(
        op0,
        P_,
        B,
        None if not cfg.get("all") else np.arange(B.size),
        keep_gradients=cfg.get("keep", 0.1),
        fraction=0.3,
        max_pixels=20000,
        border=4,
        rng=0,
    )
    g = cfg.get("gamma", 0.0) * np.trace(C) / len(d)
    C = C + g * np.eye(len(d))
    w, inf = nonneg_lasso_gram(
        C, d, lam=cfg.get("lam", 0.0), x0=w, simplex=cfg.get("simplex", True)
    )
    w = w / w.sum()
    w = np.where(w >= cfg.get("thr", 0.02) * w.max(), w, 0)
    w /= w.sum()
    q = Q(w)
    keep = w > 0
    op = LensBlur.from_rig(rig, k, D, grid.poses[keep], w[keep], cache_maps=True)
    if cfg.get("l0"):
        L = np.clip(
            l0_deblur(WarpAdjoint(op), B, weight=cfg["l0"] * cfg.get("l0decay", 1.0) ** it, x0=B),
            0,
            1,
        ).astype(np.float32)
    else:
        L = np.clip(
            tv_deblur(
                WarpAdjoint(op),
                B,
                tv_weight=cfg.get("tv", 0.02) * cfg.get("tvdecay", 1.0) ** it,
                x0=L,
                max_iter=cfg.get("admm", 10),
                cg_iter=2,
            ),
            0,
            1,
        ).astype(np.float32)
    print(
        it, "Q", q, "lat", round(psnr(L, S, border=4), 2), "support", int(keep.sum()), flush=True
    )
