"""Settings side by side on simulated captures: plain, aligned and pose-aligned gains.

Every capture (``--scenes`` x ``--configs`` x ``--seeds``, or ``--captures``)
is simulated once (``dualdeblur.bench.make_capture``) and deblurred blind
(COR starting at the optical centre) with each ``--settings`` JSON in turn
(``Settings`` fields; the MDF step's ``seed`` is the capture's). Per run it
prints the wall time of the deblurring and the gains over the blurred input
(dB, narrow / wide) in PSNR, aligned PSNR and pose-aligned PSNR, the SSIM
change and the narrow depth RMSE (and that of the blurred pair); at the end
the mean gains per settings.

To compare code instead of settings, run the same command with another
checkout first on ``PYTHONPATH`` (e.g. ``PYTHONPATH=../old/src python
benchmarks/bench_settings.py ...``).

Usage::

    python benchmarks/bench_settings.py --settings '{}' '{"latent_cg_iter": 2}'
        [--size 370x250] [--blur-px PX] [--scenes S,S] [--configs C,C] [--seeds 0,1]
        [--captures scene:config:seed,...] [--enlarge] [--true-depth]

``--true-depth`` replaces the depth step by the true depth of both lenses
(``pipeline_method(true_depth=True)``, an oracle diagnostic).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dualdeblur.bench import make_capture
from dualdeblur.bench.harness import method_blurred, pipeline_method, score
from dualdeblur.data import load_scene
from dualdeblur.pipeline import Settings

METRICS = ("psnr", "psnr_aligned", "psnr_pose_aligned", "ssim")


def _captures(args) -> list[tuple[str, str, int]]:
    if args.captures:
        out = []
        for item in args.captures.split(","):
            scene, config, seed = item.split(":")
            out.append((scene, config, int(seed)))
        return out
    return [
        (scene, config, int(seed))
        for scene in args.scenes.split(",")
        for config in args.configs.split(",")
        for seed in args.seeds.split(",")
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--settings", nargs="+", required=True, metavar="JSON")
    p.add_argument("--size", default="370x250", help="WxH (default 370x250)")
    p.add_argument("--blur-px", type=float, default=None, help="default: the bench's for the size")
    p.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    p.add_argument("--configs", default="narrow-narrow,narrow-wide,wide-wide")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--captures", default="", help="scene:config:seed,... instead of the grid")
    p.add_argument("--protocol", default="standard")
    p.add_argument("--enlarge", action="store_true", help="enlarge the scene for large views")
    p.add_argument(
        "--true-depth", action="store_true", help="hold the true depth (an oracle diagnostic)"
    )
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    variants = [json.loads(s) for s in args.settings]
    gains = {i: [] for i in range(len(variants))}
    extra = {"enlarge": True} if args.enlarge else {}
    for scene, config, seed in _captures(args):
        cap = make_capture(
            load_scene(scene),
            config=config,
            seed=seed,
            size=size,
            blur_px=args.blur_px,
            protocol=args.protocol,
            **extra,
        )
        base = score(cap, method_blurred(cap, Settings()))
        for i, options in enumerate(variants):
            over = {"max_blur_px": args.blur_px} if args.blur_px else {}
            settings = Settings(**{**over, **options, "seed": seed})
            t0 = time.perf_counter()
            est = pipeline_method(true_depth=args.true_depth)(cap, settings)
            seconds = time.perf_counter() - t0
            s = score(cap, est)
            g = {m: [s[(k, m)] - base[(k, m)] for k in ("narrow", "wide")] for m in METRICS}
            gains[i].append(g)
            print(
                f"{scene} {config} seed {seed} settings {i}: {seconds:5.1f} s; "
                f"plain {g['psnr'][0]:+.2f}/{g['psnr'][1]:+.2f} "
                f"aligned {g['psnr_aligned'][0]:+.2f}/{g['psnr_aligned'][1]:+.2f} "
                f"pose-aligned {g['psnr_pose_aligned'][0]:+.2f}/{g['psnr_pose_aligned'][1]:+.2f} "
                f"SSIM {g['ssim'][0]:+.3f}/{g['ssim'][1]:+.3f} "
                f"depth RMSE {s[('narrow', 'depth_rmse')]:.3f} m "
                f"(blurred pair {base[('narrow', 'depth_rmse')]:.3f})",
                flush=True,
            )
    for i, text in enumerate(args.settings):
        m = {k: float(np.mean([np.mean(g[k]) for g in gains[i]])) for k in METRICS}
        print(
            f"mean of settings {i} {text}: plain {m['psnr']:+.3f} aligned "
            f"{m['psnr_aligned']:+.3f} pose-aligned {m['psnr_pose_aligned']:+.3f} "
            f"SSIM {m['ssim']:+.4f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
