"""DL-BMD with Settings overrides on the equal-window grid of Table S1: mean gains.

    python benchmarks/settings_grid.py [--seed 2 3] [--settings JSON ...] [--size 192x128]

Runs the pipeline (blind: the COR starts at the optical centre, as in
``dualdeblur bench table-s1``) once per ``--settings`` JSON object (``{}`` =
the defaults) on 3 configurations (narrow-narrow, narrow-wide, wide-wide;
``--configs`` picks, ``unconstrained`` adds Table S1's unconstrained protocol) x
the 3 bundled scenes x ``--seed`` seeds, and prints for each the mean gain
over the blurred input (dB, both lenses) per configuration, plain, aligned
(translation), rotation-aligned and pose-aligned (the true pose about the true
COR, :func:`dualdeblur.metrics.align_pose`), and the narrow depth RMSE
(median, max).
For choosing a setting on seeds that are *not* the acceptance's (0, 1): e.g. ::

    python benchmarks/settings_grid.py --seed 2 3 --settings '{}' '{"alpha_base": 3}'
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dualdeblur.bench.cli import parse_size
from dualdeblur.bench.harness import (
    bench_settings,
    blur_for_size,
    make_capture,
    pipeline_method,
    run_methods,
    score,
)
from dualdeblur.data import SCENES, load_scene

#: Gains printed per configuration, in this order.
SCORES = ("psnr", "psnr_aligned", "psnr_rotation_aligned", "psnr_pose_aligned")

CONFIGS = ("narrow-narrow", "narrow-wide", "wide-wide")
#: The unconstrained protocol of Table S1 (narrow-wide, unequal windows, random COR); on
#: request only (``--configs unconstrained``).
UNCONSTRAINED = "unconstrained"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[2, 3], help="capture seeds")
    ap.add_argument("--settings", nargs="+", default=["{}"], help="JSON Settings overrides")
    ap.add_argument("--size", type=parse_size, default=(192, 128), help="WxH of both views")
    ap.add_argument(
        "--configs",
        nargs="+",
        default=list(CONFIGS),
        choices=(*CONFIGS, UNCONSTRAINED),
        help="configurations (and/or the unconstrained protocol)",
    )
    args = ap.parse_args(argv)
    variants = [json.loads(s) for s in args.settings]
    blur = blur_for_size(args.size)
    gains = [{} for _ in variants]
    depth = [[] for _ in variants]
    t0 = time.perf_counter()
    for scene_name in SCENES:
        scene = load_scene(scene_name)
        for config in args.configs:
            for seed in args.seed:
                # the unconstrained protocol: a narrow-wide rig with drawn windows and COR
                rig_config, protocol = (config, "standard")
                if config == UNCONSTRAINED:
                    rig_config, protocol = "narrow-wide", "unconstrained"
                cap = make_capture(
                    scene,
                    config=rig_config,
                    protocol=protocol,
                    seed=seed,
                    size=args.size,
                    blur_px=blur,
                )
                base = bench_settings(blur, seed=seed)
                ref = score(cap, run_methods(cap, ["blurred"], settings=base)["blurred"])
                for i, over in enumerate(variants):
                    fn = pipeline_method("dl-bmd", **over)
                    sc = score(cap, run_methods(cap, {"v": fn}, settings=base)["v"])
                    for lens in ("narrow", "wide"):
                        for m in SCORES:
                            g = sc[(lens, m)] - ref[(lens, m)]
                            gains[i].setdefault((config, m), []).append(g)
                            gains[i].setdefault(("all", m), []).append(g)
                    depth[i].append(sc[("narrow", "depth_rmse")])
                print(
                    f"  {scene_name} {config} seed {seed} done ({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
    cols = [*args.configs, "all"]
    print(
        "settings | "
        + " | ".join(f"{c} plain / aligned / rotation-aligned / pose-aligned" for c in cols)
        + " | depth med / max"
    )
    for over, g, d in zip(variants, gains, depth, strict=True):
        mean = {k: float(np.mean(v)) for k, v in g.items()}
        cells = [" / ".join(f"{mean[(c, m)]:+.2f}" for m in SCORES) for c in cols]
        tail = f" | {np.median(d):.2f} / {max(d):.2f}"
        print(f"{json.dumps(over)} | " + " | ".join(cells) + tail)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
