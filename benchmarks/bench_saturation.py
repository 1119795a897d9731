"""Clipped highlights as a hinge (one-sided) data term, on phone-style captures (issue 19).

MODE ``off``: every pixel fitted (the default); ``hinge``: a stored channel at
``dualdeblur.phone.CLIP_LEVEL`` or above only bounds the blur from below, in
the MDF and latent steps (``dualdeblur.pipeline.steps.hinge_target``, the
target renewed every ``HINGE_ROUND_ITER`` ADMM iterations); ``hinge-free``:
the same with the latent images not capped at 1 inside the loop (highlights
brighter than the white level). 3 scenes x SEEDS at scale 0.25, the true rig
(COR 0), HIGHLIGHT_SHARE of the sharp main view at the white level; prints the
mean plain PSNR of the written tele and main JPEGs per capture.

Usage: ``python benchmarks/bench_saturation.py MODE [SEEDS] [HIGHLIGHT_SHARE]``
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import dualdeblur.phone as phone
import dualdeblur.pipeline.steps as steps
from dualdeblur.data import load_scene
from dualdeblur.io import read_image
from dualdeblur.metrics.image import psnr
from dualdeblur.phonesim import simulate_phone, write_phone_capture
from dualdeblur.photo import read_photo

mode = sys.argv[1]
seeds = [int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "0,1").split(",")]
share = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01
phone.SATURATION = mode != "off"
if mode == "hinge-white":
    phone.CLIP_ALL_CHANNELS = True
if mode == "hinge-mdf":
    steps.HINGE_LATENT = False
if mode == "hinge-latent":
    steps.HINGE_MDF = False
if mode == "hinge-free":
    steps.LATENT_CEILING = np.inf
res = []
for sc in ["motorcycle", "layers-coffee", "layers-astronaut"]:
    s = load_scene(sc)
    for seed in seeds:
        cap = simulate_phone(s.image, s.depth, scale=0.25, rng=seed, highlight_share=share)
        with tempfile.TemporaryDirectory() as t:
            f = write_phone_capture(cap, Path(t) / "c")
            pair = phone.read_photos(f / "tele.jpg", f / "main.jpg")
            truth = {k: read_image(f / "truth" / f"{k}.png") for k in ("narrow", "wide")}
            out = Path(t) / "o"
            phone.deblur_photos(pair, cap.rig.with_cor(np.zeros(3)), out)
            got = [
                psnr(read_photo(out / f"{n}.jpg")[0], truth[k], border=16)
                for n, k in (("tele", "narrow"), ("main", "wide"))
            ]
        res.append(np.mean(got))
        print(
            f"{mode} {sc} {seed} tele {got[0]:.3f} main {got[1]:.3f} mean {res[-1]:.3f}",
            flush=True,
        )
print(f"{mode} share {share} seeds {seeds} mean {np.mean(res):.3f}")
