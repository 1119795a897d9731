"""DL-BMD on one simulated capture, with the truth as a yardstick at every step.

    python benchmarks/bench_blind.py CAPTURE_DIR [--settings JSON] [--true-cor] [--trace]

Prints one JSON line: PSNR of the blurred and the deblurred views against the
sharp truth (8 px border), also after the best translation (``aligned_*``)
and the best camera rotation (``rotation_aligned_*``),
the *MDF quality* of each final MDF (the true sharp image reblurred with the
estimated MDF on the true depth and COR, PSNR against the blurred input: the
truth MDF scores about 41 dB on the motorcycle capture, a delta at the
identity scores the blurred PSNR), the *reblur residual* of each view (the
result blurred with its own MDF, depth and COR against the input, RMS in grey
levels of 255, 8 px border; ``dualdeblur evaluate``'s figure per view), the
final COR and the wall time.
``--trace`` also prints, after every MDF step, that MDF quality at the current
scale and the PSNR of the grey latent images (both against the truth
downscaled to that scale). ``--true-cor`` starts (and, without the COR step,
keeps) the COR at the truth; by default it starts at the rig file's.

Settings are a JSON object of :class:`dualdeblur.pipeline.Settings` fields,
e.g. ``'{"prior": "none"}'`` or ``'{"estimate_cor": true}'``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from dualdeblur import pipeline as P
from dualdeblur.blur import LensBlur
from dualdeblur.camera import read_rig
from dualdeblur.metrics import psnr, psnr_aligned, psnr_rotation_aligned
from dualdeblur.synth import read_capture

BORDER = 8


def mdf_quality(rig, lens, sharp, depth, blurred, poses, mdf, border):
    """PSNR (dB) of the sharp image reblurred with ``mdf`` against ``blurred``."""
    keep = np.asarray(mdf) > 0
    op = LensBlur.from_rig(rig, lens, depth, poses[keep], np.asarray(mdf)[keep])
    return psnr(op.forward(sharp), blurred, border=border)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("capture", type=Path)
    ap.add_argument("--settings", default="{}", help="JSON object of Settings fields")
    ap.add_argument("--true-cor", action="store_true", help="start the COR at the truth")
    ap.add_argument("--trace", action="store_true", help="print the MDF quality per step")
    args = ap.parse_args(argv)
    cap = read_capture(args.capture)
    truth = cap.truth
    if truth is None:
        ap.error(f"{args.capture} has no truth/ folder (simulate it with dualdeblur synth)")
    start = read_rig(args.capture / "rig.toml")
    if args.true_cor:
        start = start.with_cor(truth.cor)
    settings = P.Settings(**json.loads(args.settings))
    cache = {}

    def traced_mdf(state, s):
        P.mdf_step(state, s)
        rig = state["rig"].with_cor(truth.cor)
        row = {"scale": state["scale_index"], "poses": len(state["grid"])}
        for k in P.LENSES:
            lens = rig.lens(k)
            if (k, lens.shape) not in cache:
                sharp = P._resize(getattr(truth, k), lens).mean(axis=2)
                depth = cv2.resize(
                    getattr(truth, "depth_" + k), lens.shape[::-1], interpolation=cv2.INTER_NEAREST
                )
                cache[(k, lens.shape)] = (sharp, depth)
            sharp, depth = cache[(k, lens.shape)]
            q = mdf_quality(
                rig,
                k,
                sharp,
                depth,
                state["blurred_grey"][k],
                state["grid"].poses,
                state["mdf"][k],
                4,
            )
            row[f"mdf_quality_{k}"] = round(q, 2)
            row[f"latent_{k}"] = round(psnr(P._grey(state["latent"][k]), sharp, border=4), 2)
        row["cor"] = np.round(state["rig"].cor, 3).tolist()
        print(json.dumps(row), flush=True)

    steps = P.Steps(mdf=traced_mdf) if args.trace else P.Steps()
    t0 = time.perf_counter()
    res = P.deblur(cap.narrow, cap.wide, start, settings=settings, steps=steps)
    out = {
        "capture": str(args.capture),
        "settings": json.loads(args.settings),
        "true_cor_start": args.true_cor,
        "time_s": round(time.perf_counter() - t0, 1),
    }
    for k in P.LENSES:
        out[f"psnr_blurred_{k}"] = round(
            psnr(getattr(cap, k), getattr(truth, k), border=BORDER), 2
        )
        out[f"psnr_deblurred_{k}"] = round(
            psnr(getattr(res, k), getattr(truth, k), border=BORDER), 2
        )
        for name, img in (("blurred", getattr(cap, k)), ("deblurred", getattr(res, k))):
            out[f"aligned_{name}_{k}"] = round(
                psnr_aligned(img, getattr(truth, k), border=BORDER), 2
            )
            out[f"rotation_aligned_{name}_{k}"] = round(
                psnr_rotation_aligned(img, getattr(truth, k), cap.rig.lens(k).K, border=BORDER),
                2,
            )
        out[f"mdf_quality_{k}"] = round(
            mdf_quality(
                cap.rig,
                k,
                getattr(truth, k),
                getattr(truth, "depth_" + k),
                getattr(cap, k),
                res.poses,
                getattr(res, "mdf_" + k),
                BORDER,
            ),
            2,
        )
        own = LensBlur.from_rig(
            start.with_cor(res.cor),
            k,
            getattr(res, "depth_" + k),
            res.poses,
            getattr(res, "mdf_" + k),
        )
        r = (own.forward(getattr(res, k)) - getattr(cap, k))[BORDER:-BORDER, BORDER:-BORDER]
        out[f"reblur_rms_{k}"] = round(
            255.0 * float(np.sqrt(np.mean(r.astype(np.float64) ** 2))), 2
        )
    out["cor"] = np.round(res.cor, 3).tolist()
    out["cor_truth"] = np.round(truth.cor, 3).tolist()
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
