"""Deblurring sRGB-encoded photos in linear light or as they are (issue 19).

A camera's blur happens in linear light; a JPEG or PNG from a phone holds
sRGB-encoded values. For each capture (``make_capture``, 370x250, 15 px) the
simulator's blurred views and truth are taken as linear light and encoded
with the sRGB curve (:func:`dualdeblur.colour.linear_to_srgb`), as a phone
would store them (no compression, no clipping beyond [0, 1]). DL-BMD
(``bench_settings``) then deblurs them two ways: **as sRGB** (the encoded
values fed to the linear blur model, what the pipeline does with a photo
today) and **linear** (decoded by :func:`dualdeblur.colour.srgb_to_linear`,
deblurred, encoded again). Both are scored as sRGB images against the encoded
truth (plain PSNR, dB, mean of the two views).

Usage::

    python benchmarks/bench_linear_light.py [--scenes motorcycle,layers-coffee,layers-astronaut]
        [--configs narrow-wide,wide-wide] [--seeds 0,1]
"""

from __future__ import annotations

import argparse

import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.bench.spec import bench_settings, blur_for_size
from dualdeblur.colour import linear_to_srgb, srgb_to_linear
from dualdeblur.data import load_scene
from dualdeblur.metrics.image import psnr
from dualdeblur.pipeline import deblur

SIZE = (370, 250)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--configs", default="narrow-wide,wide-wide")
    ap.add_argument("--seeds", default="0,1")
    args = ap.parse_args(argv)
    blur = blur_for_size(SIZE)
    means = {"blurred": [], "as sRGB": [], "linear": []}
    for scene in args.scenes.split(","):
        for config in args.configs.split(","):
            for seed in (int(s) for s in args.seeds.split(",")):
                cap = make_capture(load_scene(scene), config=config, seed=seed, size=SIZE)
                rig = cap.rig.with_cor(np.zeros(3))  # blind: the COR starts at the centre
                settings = bench_settings(blur, seed=seed)
                views = {k: linear_to_srgb(getattr(cap, k)) for k in ("narrow", "wide")}
                truth = {k: linear_to_srgb(getattr(cap.truth, k)) for k in ("narrow", "wide")}
                as_srgb = deblur(views["narrow"], views["wide"], rig, settings=settings)
                lin = deblur(
                    srgb_to_linear(views["narrow"]),
                    srgb_to_linear(views["wide"]),
                    rig,
                    settings=settings,
                )
                row = {
                    "blurred": [psnr(views[k], truth[k]) for k in truth],
                    "as sRGB": [psnr(getattr(as_srgb, k), truth[k]) for k in truth],
                    "linear": [psnr(linear_to_srgb(getattr(lin, k)), truth[k]) for k in truth],
                }
                for name, v in row.items():
                    means[name].append(float(np.mean(v)))
                cells = ", ".join(f"{n} {v[0]:.2f}/{v[1]:.2f}" for n, v in row.items())
                print(f"{scene} {config} seed {seed}: {cells}", flush=True)
    ahead = sum(a > b for a, b in zip(means["linear"], means["as sRGB"], strict=True))
    print(
        "mean PSNR (dB): "
        + ", ".join(f"{n} {np.mean(v):.3f}" for n, v in means.items())
        + f"; linear ahead on {ahead} of {len(means['linear'])} captures"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
