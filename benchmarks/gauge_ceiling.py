"""What a perfect blind estimate scores: the sharp view moved to the blur's mean pose.

    python benchmarks/gauge_ceiling.py [--seed 0 1] [--scenes motorcycle,...] [--protocols ...]

A blind estimate is defined up to a global camera pose; DL-BMD returns each
view at its MDF's mean pose (``Settings.centre``), which is where the blurred
photo itself sits. The simulator's sharp views (the truth) are at the
trajectory's start. For every bench capture (192x128, the ``bench`` defaults)
this renders the *true* sharp view at the true MDF's mean pose, about the true
COR with the true depth (:class:`dualdeblur.blur.LensBlur`, one pose), and
scores it against the truth, with the blurred view beside it, after

- ``psnr_rotation_aligned``: the best camera rotation about the optical
  centre (a homography, :func:`dualdeblur.metrics.align_rotation`);
- ``psnr_pose_aligned``: the best camera pose about the true COR with the
  true depth (:func:`dualdeblur.metrics.align_pose`).

With equal exposure windows the mean pose is near the start and the COR near
the lens, and both alignments agree. On the unconstrained protocol a window
may start late and the COR lies up to 30 cm away: the mean pose then differs
from the truth's by a rotation *and* a depth-dependent parallax, which a
homography cannot undo, and the perfect image scores no better than the
blurred input after a rotation. The last lines print the means per protocol.
"""

from __future__ import annotations

import argparse

import numpy as np

from dualdeblur.bench.harness import BORDER, DEFAULT_SIZE, make_capture
from dualdeblur.blur import LensBlur
from dualdeblur.data import load_scene
from dualdeblur.geometry import lens_cor
from dualdeblur.metrics import psnr_pose_aligned, psnr_rotation_aligned

LENSES = ("narrow", "wide")


def at_mean_pose(capture, which: str) -> np.ndarray:
    """The true sharp view rendered at the true MDF's mean pose (true COR and depth)."""
    t = capture.truth
    mdf = getattr(t, f"mdf_{which}")
    mean = (t.poses * mdf[:, None]).sum(axis=0) / mdf.sum()
    sharp = getattr(t, which)
    op = LensBlur.from_rig(
        capture.rig.with_cor(t.cor), which, getattr(t, f"depth_{which}"), mean[None], np.ones(1)
    )
    out = np.stack([op.forward(sharp[..., c]) for c in range(sharp.shape[2])], axis=2)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def scores(capture, which: str) -> dict:
    """``{(image, metric): dB}`` for image in (perfect, blurred)."""
    t = capture.truth
    sharp = getattr(t, which)
    K = capture.rig.lens(which).K
    z = getattr(t, f"depth_{which}")
    cor = lens_cor(t.cor, capture.rig.lens_baseline(which))
    out = {}
    for name, img in (
        ("perfect", at_mean_pose(capture, which)),
        ("blurred", getattr(capture, which)),
    ):
        out[(name, "rotation")] = psnr_rotation_aligned(img, sharp, K, border=BORDER)
        out[(name, "pose")] = psnr_pose_aligned(img, sharp, K, z, cor, border=BORDER)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--protocols", default="standard,unconstrained")
    args = ap.parse_args(argv)
    keys = [(n, m) for n in ("perfect", "blurred") for m in ("rotation", "pose")]
    print(
        f"{'protocol':14s} {'scene':17s} {'seed':>4s} {'lens':6s} "
        + " ".join(f"{n[:7]}/{m[:3]:>8s}" for n, m in keys)
    )
    means = {}
    for proto in args.protocols.split(","):
        for scene_name in args.scenes.split(","):
            scene = load_scene(scene_name)
            for seed in args.seed:
                capture = make_capture(
                    scene, config="narrow-wide", protocol=proto, seed=seed, size=DEFAULT_SIZE
                )
                for k in LENSES:
                    s = scores(capture, k)
                    for key in keys:
                        means.setdefault((proto, key), []).append(s[key])
                    print(
                        f"{proto:14s} {scene_name:17s} {seed:4d} {k:6s} "
                        + " ".join(f"{s[key]:16.2f}" for key in keys)
                    )
    for proto in args.protocols.split(","):
        print(
            f"mean {proto:14s} "
            + ", ".join(f"{n} {m}-aligned {np.mean(means[(proto, (n, m))]):.2f}" for n, m in keys)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
