"""Does the blind objective pin the COR? DL-BMD run with the COR held at candidates.

    python benchmarks/cor_profile.py [--seed 0 1] [--scenes motorcycle,...]
        [--protocol unconstrained] [--random 2] [--fast-adjoint]

For every bench capture (narrow-wide, 192x128, the ``bench`` defaults) the
blind pipeline runs once per candidate COR, with the COR *held* there (the COR
step off): the optical centre (the blind start), the truth, its negative, half
of it, and ``--random`` points drawn uniformly in the unconstrained protocol's
+-30 cm cube. For each run it prints the distance of the candidate from the
truth, the blind energy of the final result

    E = sum_k 1/2 ||M_k L_k - B_k||^2 + tv_weight TV(L_k)

(``M_k`` the exact operator with the result's own MDF and depth and the held
COR; ``L_k`` the final RGB latent image, ``B_k`` the blurred input; the latent
step's objective at the end, relative to the optical centre's) and the
pose-aligned PSNR gain over the blurred input (mean of both lenses). If the
blind objective identified the COR, ``E`` would be lowest at the truth, and a
profile of ``E`` over the COR (re-fitting the MDFs, depth and latent images at
each COR) would be a COR estimator. Each capture's header also gives ``E`` of
the true solution itself (the true sharp views, MDFs, depth and COR; with and
without the roll, which the default pan/tilt MDF cannot represent): where it
is above the blind results', the objective's minimum is not the truth at all
(the bias of joint MAP estimation towards smooth latent images, Levin et al.
2009). The last line counts on how many captures the held truth has the
lowest energy and the best gain, the energy's rank of the truth, and on how
many the true solution's energy is below every blind result's.

The latent step uses the exact adjoint unless ``--fast-adjoint``
(:class:`dualdeblur.blur.WarpAdjoint` is poor with a far COR, docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from dualdeblur.bench.harness import (
    DEFAULT_SIZE,
    _rgb,
    bench_settings,
    blur_for_size,
    make_capture,
    pose_aligned_psnr,
)
from dualdeblur.blur import LensBlur
from dualdeblur.data import load_scene
from dualdeblur.pipeline import LENSES, deblur
from dualdeblur.solve.latent import total_variation
from dualdeblur.synth import UNCONSTRAINED_COR_HALF_WIDTH


def candidates(true_cor, n_random: int, rng) -> dict[str, np.ndarray]:
    """The held CORs (metres, wide frame): fixed ones, then ``n_random`` in the cube."""
    t = np.asarray(true_cor, np.float64)
    out = {"centre": np.zeros(3), "truth": t, "-truth": -t, "truth/2": t / 2}
    h = UNCONSTRAINED_COR_HALF_WIDTH
    for i in range(n_random):
        out[f"random{i}"] = rng.uniform(-h, h, 3)
    return out


def energy(capture, rig, views, depth, poses, mdfs, tv_weight: float) -> float:
    """``sum_k 1/2 ||M_k L_k - B_k||^2 + tv_weight TV(L_k)`` for the lenses' ``views`` (RGB)."""
    e = 0.0
    for k in LENSES:
        op = LensBlur.from_rig(rig, k, depth[k], poses, mdfs[k])
        latent = _rgb(views[k])
        r = op.forward(latent) - getattr(capture, k)
        e += 0.5 * float(np.sum(r.astype(np.float64) ** 2))
        e += tv_weight * total_variation(latent)
    return e


def blind_energy(capture, rig, result, tv_weight: float) -> float:
    """:func:`energy` of a DL-BMD result under its own MDFs and depth and ``rig``'s COR."""
    return energy(
        capture,
        rig,
        {k: getattr(result, k) for k in LENSES},
        {k: getattr(result, f"depth_{k}") for k in LENSES},
        result.poses,
        {k: getattr(result, f"mdf_{k}") for k in LENSES},
        tv_weight,
    )


def true_energy(capture, tv_weight: float, *, roll: bool = True) -> float:
    """:func:`energy` of the truth: views, MDFs, depth, COR (roll dropped unless ``roll``)."""
    t = capture.truth
    poses = np.array(t.poses, np.float64)
    if not roll:
        poses[:, 2] = 0.0
    return energy(
        capture,
        capture.rig.with_cor(t.cor),
        {k: getattr(t, k) for k in LENSES},
        {k: getattr(t, f"depth_{k}") for k in LENSES},
        poses,
        {k: getattr(t, f"mdf_{k}") for k in LENSES},
        tv_weight,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--protocol", default="unconstrained", choices=("standard", "unconstrained"))
    ap.add_argument("--random", type=int, default=2, help="random candidates per capture")
    ap.add_argument("--fast-adjoint", action="store_true", help="WarpAdjoint in the latent step")
    args = ap.parse_args(argv)
    lowest, best, below, ranks = 0, 0, 0, []
    n = 0
    for scene_name in args.scenes.split(","):
        scene = load_scene(scene_name)
        for seed in args.seed:
            cap = make_capture(scene, config="narrow-wide", protocol=args.protocol, seed=seed)
            s = replace(
                bench_settings(blur_for_size(DEFAULT_SIZE), seed=seed),
                fast_adjoint=args.fast_adjoint,
            )
            true_cor = np.asarray(cap.truth.cor, np.float64)
            rng = np.random.default_rng(1000 + seed)
            blurred = {k: pose_aligned_psnr(cap, k, getattr(cap, k)) for k in LENSES}
            rows = {}
            for name, c in candidates(true_cor, args.random, rng).items():
                t0 = time.perf_counter()
                rig = cap.rig.with_cor(c)
                res = deblur(cap.narrow, cap.wide, rig, settings=s)
                energy = blind_energy(cap, rig, res, s.tv_weight)
                gain = np.mean(
                    [pose_aligned_psnr(cap, k, _rgb(getattr(res, k))) - blurred[k] for k in LENSES]
                )
                dist = float(np.linalg.norm(c - true_cor))
                rows[name] = (dist, energy, gain, time.perf_counter() - t0)
            e0 = rows["centre"][1]
            e_true = true_energy(cap, s.tv_weight)
            e_pan_tilt = true_energy(cap, s.tv_weight, roll=False)
            below += e_true < min(r[1] for r in rows.values())
            print(
                f"{scene_name} seed {seed}, true COR {np.round(true_cor, 3).tolist()} m; "
                f"the truth's own E/E(centre) {e_true / e0:.4f} ({e_pan_tilt / e0:.4f} "
                "without its roll):"
            )
            for name, (dist, energy, gain, secs) in rows.items():
                print(
                    f"  {name:8s} |c - truth| {dist:.3f} m  E/E(centre) {energy / e0:.4f}  "
                    f"gain {gain:+.2f} dB  ({secs:.0f} s)",
                    flush=True,
                )
            by_energy = sorted(rows, key=lambda m: rows[m][1])
            lowest += by_energy[0] == "truth"
            best += max(rows, key=lambda m: rows[m][2]) == "truth"
            ranks.append(by_energy.index("truth") + 1)
            n += 1
    print(
        f"truth lowest energy on {lowest} of {n} captures, best gain on {best} of {n}; "
        f"its energy rank {ranks} (of {len(rows)}); the true solution's energy below every "
        f"blind result's on {below} of {n}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
