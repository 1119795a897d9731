"""The photo workflow on phone-style captures: the inferred rig, and what it costs (issue 19).

For each scene and seed, ``dualdeblur.phonesim`` simulates what a phone's dual
camera writes (tele and main JPEGs with EXIF, blur in linear light, sRGB,
clipped highlights, a small lens rotation drawn from the seed), the capture is
written to a temporary folder and read back as a user's photos are, and:

* the rig is inferred from the photos (:func:`dualdeblur.phone.infer_rig`) and
  compared with the true one: focal ratio (%), the tele centre's place in the
  main photo at infinite depth (px of the main photo), the rotation per axis
  (degrees);
* the pair is deblurred (:func:`dualdeblur.phone.deblur_photos`, the CLI's
  path) with the inferred rig and with the true rig (its COR set to 0, where
  DL-BMD starts, as for the inferred one), and with ``--linear off`` variants
  when asked; plain PSNR of the written JPEGs against the sharp truth (sRGB,
  dB, 16 px border), tele and main.

Usage::

    python benchmarks/bench_phone.py [--scenes motorcycle,layers-coffee,layers-astronaut]
        [--seeds 0,1] [--scale 0.25] [--variants inferred,true,true-srgb] [--rig-only]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from dualdeblur.data import load_scene
from dualdeblur.io import read_image
from dualdeblur.metrics.image import psnr
from dualdeblur.phone import deblur_photos, infer_rig, read_photos
from dualdeblur.phonesim import simulate_phone, write_phone_capture
from dualdeblur.photo import read_photo

BORDER = 16
#: The variants: the rig deblurred with, and whether photos are decoded to linear light.
VARIANTS = {"inferred": ("inferred", True), "true": ("true", True), "true-srgb": ("true", False)}


def centre_in_main(rig) -> np.ndarray:
    """The tele centre's place in the main photo at infinite depth, less the main's centre."""
    H = rig.homography_wide_to_narrow()
    c = np.array([*rig.narrow.principal_point, 1.0])
    w = np.linalg.solve(H, c)
    return w[:2] / w[2] - np.asarray(rig.wide.principal_point)


def rig_errors(inferred, true) -> dict:
    ratio_i = inferred.narrow.focal_px / inferred.wide.focal_px
    ratio_t = true.narrow.focal_px / true.wide.focal_px
    d_rot = np.degrees(inferred.rotation - true.rotation)
    return {
        "ratio_%": 100 * (ratio_i / ratio_t - 1),
        "offset_px": float(np.linalg.norm(centre_in_main(inferred) - centre_in_main(true))),
        "rot_x": d_rot[0],
        "rot_y": d_rot[1],
        "rot_z": d_rot[2],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--scale", type=float, default=0.25, help="of the phone's 12 MP photos")
    ap.add_argument("--variants", default="inferred,true", help=",".join(VARIANTS))
    ap.add_argument("--rig-only", action="store_true", help="only the rig's errors")
    args = ap.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    rows = []
    for scene_name in args.scenes.split(","):
        scene = load_scene(scene_name)
        for seed in (int(s) for s in args.seeds.split(",")):
            cap = simulate_phone(scene.image, scene.depth, scale=args.scale, rng=seed)
            with tempfile.TemporaryDirectory() as tmp:
                folder = write_phone_capture(cap, Path(tmp) / "cap")
                pair = read_photos(folder / "tele.jpg", folder / "main.jpg")
                t0 = time.perf_counter()
                inferred = infer_rig(pair)
                row = {"capture": f"{scene_name}:{seed}", "fit_s": time.perf_counter() - t0}
                row.update(rig_errors(inferred.rig, cap.rig))
                truth = {k: read_image(folder / "truth" / f"{k}.png") for k in ("narrow", "wide")}
                row["blurred"] = np.mean(
                    [
                        psnr(pair.tele, truth["narrow"], border=BORDER),
                        psnr(pair.main, truth["wide"], border=BORDER),
                    ]
                )
                if not args.rig_only:
                    for v in variants:
                        which, linear = VARIANTS[v]
                        rig = (
                            inferred.rig if which == "inferred" else cap.rig.with_cor(np.zeros(3))
                        )
                        out = Path(tmp) / f"out_{v}"
                        t0 = time.perf_counter()
                        deblur_photos(pair, rig, out, linear=linear)
                        row[f"{v}_s"] = time.perf_counter() - t0
                        got = [
                            psnr(read_photo(out / f"{n}.jpg")[0], truth[k], border=BORDER)
                            for n, k in (("tele", "narrow"), ("main", "wide"))
                        ]
                        row[f"{v}_tele"], row[f"{v}_main"] = got
                        row[v] = float(np.mean(got))
            rows.append(row)
            print(
                "  ".join(
                    f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()
                ),
                flush=True,
            )
    keys = [k for k in rows[0] if k != "capture"]
    print("\nmean  " + "  ".join(f"{k} {np.mean([r[k] for r in rows]):.3f}" for k in keys))
    print("max|.| " + "  ".join(f"{k} {np.max([abs(r[k]) for r in rows]):.3f}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
