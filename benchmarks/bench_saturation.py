"""Clipped highlights left out of the data terms, on phone-style captures (issue 19).

Usage: ``python benchmarks/bench_saturation.py MODE`` with MODE ``off`` (every
pixel fitted), ``all`` (pixels at 0.98 of full scale or above left out of the
MDF and latent steps, ``deblur_photos(saturation=True)``), ``mdf-only`` or
``latent-only``. 3 scenes x seeds 0-1 at scale 0.25, the true rig (COR 0);
prints the mean plain PSNR of the written tele and main JPEGs per capture.
(Measured and not adopted: the code it needs exists at the commit that added
this script only; docs/experiments/photos.md.)
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import dualdeblur.pipeline.driver as driver
import dualdeblur.pipeline.steps as steps
from dualdeblur.data import load_scene
from dualdeblur.io import read_image
from dualdeblur.metrics.image import psnr
from dualdeblur.phone import deblur_photos, read_photos
from dualdeblur.phonesim import simulate_phone, write_phone_capture
from dualdeblur.photo import read_photo

orig_latent = steps.latent_step
orig_mdf_call = steps.MdfStep.__call__


def latent_no_mask(state, settings):
    k = state.known
    state.known = None
    try:
        orig_latent(state, settings)
    finally:
        state.known = k


def mdf_no_mask(self, state, settings):
    k = state.known
    state.known = None
    try:
        orig_mdf_call(self, state, settings)
    finally:
        state.known = k


mode = sys.argv[1]
if mode == "mdf-only":
    steps.latent_step = latent_no_mask
    driver.latent_step = latent_no_mask
    import dualdeblur.pipeline.driver as d

    d.DL_BMD = (
        d.Steps(latent=latent_no_mask) if hasattr(d.Steps, "__dataclass_fields__") else d.DL_BMD
    )
elif mode == "latent-only":
    steps.MdfStep.__call__ = mdf_no_mask
res = []
for sc in ["motorcycle", "layers-coffee", "layers-astronaut"]:
    s = load_scene(sc)
    for seed in (int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "0,1").split(",")):
        cap = simulate_phone(
            s.image,
            s.depth,
            scale=0.25,
            rng=seed,
            highlight_share=float(sys.argv[3]) if len(sys.argv) > 3 else 0.01,
        )
        with tempfile.TemporaryDirectory() as t:
            f = write_phone_capture(cap, Path(t) / "c")
            pair = read_photos(f / "tele.jpg", f / "main.jpg")
            truth = {k: read_image(f / "truth" / f"{k}.png") for k in ("narrow", "wide")}
            out = Path(t) / "o"
            deblur_photos(pair, cap.rig.with_cor(np.zeros(3)), out, saturation=(mode != "off"))  # noqa: E501
            v = np.mean(
                [
                    psnr(read_photo(out / f"{n}.jpg")[0], truth[k], border=16)
                    for n, k in (("tele", "narrow"), ("main", "wide"))
                ]
            )
        res.append(v)
        print(mode, sc, seed, "%.3f" % v, flush=True)
print(mode, "mean %.3f" % np.mean(res))
