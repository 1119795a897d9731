"""What the pipeline's model allows: non-blind ceilings and the blind loop with the true MDF.

    python benchmarks/model_ceiling.py [--seed 0 1] [--protocols standard,unconstrained]

On the bench captures (narrow-wide, 192x128, the ``bench`` defaults) this
prints the mean pose-aligned PSNR gain over the blurred input
(:func:`dualdeblur.metrics.psnr_pose_aligned`, both lenses) of

- ``oracle``: non-blind TV deblurring with the true MDF, depth and COR
  (:func:`dualdeblur.bench.harness.nonblind_deblur`, exact adjoint);
- ``no-roll``: the same with the true MDF's roll set to 0 (what DL-BMD's
  pan/tilt MDF can represent at best, ``Settings.max_roll_px=0``);
- ``cor0``: the true MDF with the COR at the optical centre (where DL-BMD
  keeps it: its COR step is off);
- ``no-roll+cor0``: both, i.e. the best the default blind model can do with
  a perfect MDF;
- ``fast-adjoint``: ``oracle`` with the forward warp as the adjoint
  (:class:`dualdeblur.blur.WarpAdjoint`, as the pipeline's latent step) and
  20 ADMM iterations;
- ``dl-bmd``: the blind pipeline (``bench`` settings);
- ``dl-bmd-true-mdf``: the same pipeline with its MDF step replaced by the
  true MDF (roll dropped) at every scale, splatted on the scale's lattice;
- ``dl-bmd-true-mdf-cor``: that, with the COR held at the truth (and the
  exact adjoint in the latent step);
- ``dl-bmd-true-mdf-roll``: ``dl-bmd-true-mdf`` with the true MDF's roll
  kept (and a pose grid with roll, ``max_roll_px=None``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from dualdeblur.bench.harness import (
    BORDER,
    DEFAULT_SIZE,
    _blind_rig,
    _rgb,
    bench_settings,
    blur_for_size,
    make_capture,
    nonblind_deblur,
    run_methods,
)
from dualdeblur.data import load_scene
from dualdeblur.geometry import lens_cor
from dualdeblur.metrics import psnr_pose_aligned
from dualdeblur.pipeline import LENSES, Steps, centre_mdfs, deblur
from dualdeblur.poses import PoseGrid, splat_to_grid

NONBLIND = {
    "oracle": {},
    "no-roll": {"roll": False},
    "cor0": {"cor0": True},
    "no-roll+cor0": {"roll": False, "cor0": True},
    "fast-adjoint": {"fast_adjoint": True, "max_iter": 20},
}


def _pan_tilt(poses) -> np.ndarray:
    p = np.array(poses, np.float64)
    p[:, 2] = 0.0
    return p


def true_mdf_step(truth, *, roll: bool = False):
    """An MDF step that sets both MDFs to the truth's on the scale's lattice.

    The roll is dropped unless ``roll``; the lattice is the cells around the
    true poses (trilinear splatting).
    """
    poses = np.array(truth.poses, np.float64) if roll else _pan_tilt(truth.poses)
    axes = 3 if roll else 2
    corners = [np.array(o) for o in np.ndindex(*([2] * axes + [1] * (3 - axes)))]

    def step(state, settings) -> None:
        step_ = state["grid"].step
        base = np.floor(poses / step_).astype(np.int64)
        grid = PoseGrid(step_, np.unique(np.concatenate([base + o for o in corners]), axis=0))
        for k in LENSES:
            w = splat_to_grid(poses, getattr(truth, f"mdf_{k}"), grid)
            state["mdf"][k] = w / w.sum()
        state["grid"] = grid
        if settings.centre:
            centre_mdfs(state)

    return step


def gain(capture, k, image) -> float:
    """Pose-aligned PSNR of ``image`` minus the blurred view's, lens ``k`` (dB)."""
    t = capture.truth
    K = capture.rig.lens(k).K
    z = getattr(t, f"depth_{k}")
    cor = lens_cor(t.cor, capture.rig.lens_baseline(k))
    ref = getattr(t, k)

    def score(x):
        return psnr_pose_aligned(x, ref, K, z, cor, border=BORDER)

    return score(image) - score(getattr(capture, k))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--protocols", default="standard,unconstrained")
    args = ap.parse_args(argv)
    names = [*NONBLIND, "dl-bmd", "dl-bmd-true-mdf", "dl-bmd-true-mdf-cor", "dl-bmd-true-mdf-roll"]
    totals = {}
    for proto in args.protocols.split(","):
        for scene_name in args.scenes.split(","):
            scene = load_scene(scene_name)
            for seed in args.seed:
                cap = make_capture(scene, config="narrow-wide", protocol=proto, seed=seed)
                t = cap.truth
                out = {}
                for name, kw in NONBLIND.items():
                    opts = {"fast_adjoint": kw.get("fast_adjoint", False)}
                    if "max_iter" in kw:
                        opts["max_iter"] = kw["max_iter"]
                    if kw.get("roll", True) is False:
                        opts["poses"] = _pan_tilt(t.poses)
                    if kw.get("cor0"):
                        opts["cor"] = np.zeros(3)
                    out[name] = [gain(cap, k, nonblind_deblur(cap, k, **opts)) for k in LENSES]
                s = bench_settings(blur_for_size(DEFAULT_SIZE), seed=seed)
                est = run_methods(cap, ["dl-bmd"], settings=s)["dl-bmd"]
                out["dl-bmd"] = [gain(cap, k, getattr(est, k)) for k in LENSES]
                blind = _blind_rig(cap)
                for name, rig, s_, roll in (
                    ("dl-bmd-true-mdf", blind, s, False),
                    (
                        "dl-bmd-true-mdf-cor",
                        cap.rig.with_cor(t.cor),
                        replace(s, fast_adjoint=False),
                        False,
                    ),
                    ("dl-bmd-true-mdf-roll", blind, replace(s, max_roll_px=None), True),
                ):
                    steps = Steps(mdf=true_mdf_step(t, roll=roll))
                    res = deblur(cap.narrow, cap.wide, rig, settings=s_, steps=steps)
                    out[name] = [gain(cap, k, _rgb(getattr(res, k))) for k in LENSES]
                for n in names:
                    totals.setdefault((proto, n), []).extend(out[n])
                print(
                    f"{proto} {scene_name} seed {seed}: "
                    + ", ".join(f"{n} {np.mean(out[n]):+.2f}" for n in names),
                    flush=True,
                )
    for proto in args.protocols.split(","):
        print(
            f"mean {proto}: " + ", ".join(f"{n} {np.mean(totals[(proto, n)]):+.2f}" for n in names)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
