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
  kept (and a pose grid with roll, ``max_roll_px=None``);
- ``dl-bmd-true-mdf-roll-cor``: both, the true MDF with its roll and the COR
  at the truth: what the blind loop's depth and latent steps make of a
  perfect MDF and COR;
- ``dl-bmd-true-cor-blind-final``: ``dl-bmd-true-mdf-cor`` with the blind
  MDF step at the finest scale, started from the true MDF of the scale
  above, the finest scale's settings those of the coarser ones
  (:data:`FINAL_AS_COARSE`): whether the truth is a fixed point of the
  finest scale's alternation (it is not if the gain falls below
  ``dl-bmd-true-mdf-cor``'s);
- ``dl-bmd-true-cor-blind-final-gentle``: that with the gentler finest-scale
  settings :data:`FINAL_GENTLE` (``Settings.final_*``).

``--variants`` picks some of them.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from dualdeblur.bench.harness import (
    DEFAULT_SIZE,
    _blind_rig,
    _rgb,
    bench_settings,
    blur_for_size,
    make_capture,
    nonblind_deblur,
    pose_aligned_psnr,
    run_methods,
)
from dualdeblur.data import load_scene
from dualdeblur.pipeline import LENSES, Steps, centre_mdfs, deblur, mdf_step
from dualdeblur.poses import PoseGrid, splat_to_grid

#: The finest scale's settings of ``dl-bmd-true-cor-blind-final``: those of
#: the coarser scales (the defaults until 2026-12-15).
FINAL_AS_COARSE = {
    "final_keep_gradients": None,
    "final_mdf_threshold": None,
    "final_tv_weight_intermediate": None,
}
#: ... and of ``dl-bmd-true-cor-blind-final-gentle``.
FINAL_GENTLE = {
    "final_keep_gradients": 0.3,
    "final_mdf_threshold": 0.0,
    "final_tv_weight_intermediate": 0.0025,
}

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
    blurred = getattr(capture, k)
    return pose_aligned_psnr(capture, k, image) - pose_aligned_psnr(capture, k, blurred)


#: The blind loop with the true MDF: COR held at the truth, roll kept, and
#: the blind MDF step at the finest scale (from the true MDF of the scale
#: above) with these Settings overrides (``None``: the true MDF throughout).
TRUE_MDF = {
    "dl-bmd-true-mdf": {"cor": False, "roll": False},
    "dl-bmd-true-mdf-cor": {"cor": True, "roll": False},
    "dl-bmd-true-mdf-roll": {"cor": False, "roll": True},
    "dl-bmd-true-mdf-roll-cor": {"cor": True, "roll": True},
    "dl-bmd-true-cor-blind-final": {"cor": True, "roll": False, "blind_final": FINAL_AS_COARSE},
    "dl-bmd-true-cor-blind-final-gentle": {
        "cor": True,
        "roll": False,
        "blind_final": FINAL_GENTLE,
    },
}
VARIANTS = (*NONBLIND, "dl-bmd", *TRUE_MDF)


def run_variant(name, capture, settings) -> list[float]:
    """Pose-aligned gains (narrow, wide) of one variant on one capture (dB)."""
    t = capture.truth
    if name in NONBLIND:
        kw = NONBLIND[name]
        opts = {"fast_adjoint": kw.get("fast_adjoint", False)}
        if "max_iter" in kw:
            opts["max_iter"] = kw["max_iter"]
        if kw.get("roll", True) is False:
            opts["poses"] = _pan_tilt(t.poses)
        if kw.get("cor0"):
            opts["cor"] = np.zeros(3)
        return [gain(capture, k, nonblind_deblur(capture, k, **opts)) for k in LENSES]
    if name == "dl-bmd":
        est = run_methods(capture, ["dl-bmd"], settings=settings)["dl-bmd"]
        return [gain(capture, k, getattr(est, k)) for k in LENSES]
    v = TRUE_MDF[name]
    rig = capture.rig.with_cor(t.cor) if v["cor"] else _blind_rig(capture)
    # the exact adjoint with a far COR (WarpAdjoint is poor there); a roll axis with roll
    s = replace(settings, fast_adjoint=not v["cor"], max_roll_px=None if v["roll"] else 0.0)
    mdf = true_mdf_step(t, roll=v["roll"])
    if v.get("blind_final") is not None:
        s = replace(s, **v["blind_final"])
        truth_step = mdf

        def mdf(state, settings_):
            (mdf_step if state["scale_index"] == 1 else truth_step)(state, settings_)

    res = deblur(capture.narrow, capture.wide, rig, settings=s, steps=Steps(mdf=mdf))
    return [gain(capture, k, _rgb(getattr(res, k))) for k in LENSES]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--protocols", default="standard,unconstrained")
    ap.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated, of {', '.join(VARIANTS)} (default all)",
    )
    args = ap.parse_args(argv)
    names = args.variants.split(",")
    unknown = sorted(set(names) - set(VARIANTS))
    if unknown:
        ap.error(f"unknown variants {unknown}; choose from {', '.join(VARIANTS)}")
    totals = {}
    for proto in args.protocols.split(","):
        for scene_name in args.scenes.split(","):
            scene = load_scene(scene_name)
            for seed in args.seed:
                cap = make_capture(scene, config="narrow-wide", protocol=proto, seed=seed)
                s = bench_settings(blur_for_size(DEFAULT_SIZE), seed=seed)
                out = {n: run_variant(n, cap, s) for n in names}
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
