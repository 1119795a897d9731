"""End-to-end speed of DL-BMD (issue 3): a 1280x720 RGB narrow + wide pair.

The capture is the motorcycle scene, narrow-wide, ``--blur-px`` (30) px of
largest blur on the narrow lens, seed 0 (``make_capture``); the bundled scene
is enlarged (bicubic, nearest for depth) by the smallest whole factor that the
simulator accepts for the view size (4 for 1280x720; ``make_capture(...,
enlarge=True)``). A subprocess simulates the capture once; then every run is a
fresh subprocess (so ``ru_maxrss`` is the deblurring's own peak memory, the
simulator's not counted) that loads it and times ``dualdeblur.deblur`` with the
default settings (or ``--settings``). Prints, per run and as the median over
``--repeat`` runs, the wall time, the peak resident memory, the time of every
stage summed over all scales (COR, depth, MDF, latent; supplement S2f reports
these for its MATLAB code) and of the final scale's last iteration, and a host
check before and after each run (:func:`host_check_ms`: the machine is shared,
and its pace varies by a third). The deblurring's progress lines go to stderr
as it runs.

Usage::

    python benchmarks/bench_speed.py [--repeat 3] [--size 1280x720] [--blur-px 30]
        [--settings JSON [JSON ...]] [--json out.json]

Every run first calls :func:`dualdeblur.allocator.tune_allocator`, as the
``dualdeblur`` command does; the settings key ``"allocator": "default"`` (not
a :class:`Settings` field) leaves glibc's allocator as it is, e.g. ``--settings
'{}' '{"allocator": "default"}'`` to measure what the tuning gives.

With several ``--settings`` the runs interleave and the later settings' times
are also reported as ratios to the first's in the same round (the machine's
pace swings by a third between rounds, much less within one).
"""

from __future__ import annotations

import argparse
import json
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from dualdeblur.allocator import tune_allocator
from dualdeblur.bench import make_capture
from dualdeblur.data import load_scene
from dualdeblur.pipeline import Settings, deblur

#: Stages summed in the median ("start": the pre-refactor pipeline's own record).
STAGES = ("start", "depth", "cor", "mdf", "latent", "register", "total")


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)`` in pixels (argparse type)."""
    try:
        w, h = (int(p) for p in str(text).lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WIDTHxHEIGHT in pixels, e.g. 1280x720; got {text!r}"
        ) from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def host_check_ms() -> float:
    """Median time (ms) of one ``cv2.remap`` of a 1280x720 grey image: the host's pace.

    This machine is shared: the same code runs 20-40 % slower when the host is
    busy. About 1.2 ms on a quiet host; divide a run's time by it to compare runs.
    """
    h, w = 720, 1280
    img = np.random.default_rng(0).random((h, w), np.float32)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    mx, my = xs + 3.3 + 1e-3 * ys, ys - 2.7 + 5e-4 * xs
    out = np.empty_like(img)
    times = []
    for _ in range(41):
        t = time.perf_counter()
        cv2.remap(img, mx, my, cv2.INTER_LINEAR, dst=out, borderMode=cv2.BORDER_REPLICATE)
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times[1:])


def simulate_to(path, size, blur_px) -> None:
    """Simulate the bench's capture and pickle ``(narrow, wide, rig)`` to ``path``."""
    cap = make_capture(
        load_scene("motorcycle"),
        config="narrow-wide",
        seed=0,
        size=size,
        blur_px=blur_px,
        enlarge=True,
    )
    with open(path, "wb") as fh:
        pickle.dump((cap.narrow, cap.wide, cap.rig), fh, protocol=pickle.HIGHEST_PROTOCOL)


def child(capture_path, blur_px, settings_json) -> dict:
    """One timed run in this process: load the capture, deblur it, report (a dict)."""
    options = json.loads(settings_json)
    allocator = options.pop("allocator", "tuned")
    if allocator not in ("tuned", "default"):
        raise ValueError(f"allocator must be 'tuned' or 'default', got {allocator!r}")
    if allocator == "tuned":  # as the dualdeblur command does at start
        tune_allocator()
    check_before = host_check_ms()
    with open(capture_path, "rb") as fh:
        narrow, wide, rig = pickle.load(fh)
    settings = Settings(**{"max_blur_px": blur_px, **options})
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()

    def say(msg):  # progress on stderr, which the parent passes through
        print(f"  [{time.perf_counter() - t0:7.1f} s] {msg}", file=sys.stderr, flush=True)

    rig = rig.with_cor(np.zeros(3))  # blind: the COR starts at the optical centre
    res = deblur(narrow, wide, rig, settings=settings, progress=say)
    wall = time.perf_counter() - t0
    return {
        "wall_s": wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "rss_after_loading_mb": rss_before,
        "stages_s": {k: float(v) for k, v in res.timings.items()},
        "final_iteration_s": {k: float(v) for k, v in res.final_timings.items()},
        "n_poses": int(len(res.poses)),
        "host_check_ms": [check_before, host_check_ms()],
    }


def _median(runs) -> dict:
    return {
        "wall_s": statistics.median(r["wall_s"] for r in runs),
        "peak_rss_mb": max(r["peak_rss_mb"] for r in runs),
        "stages_s": {
            k: statistics.median(r["stages_s"].get(k, 0.0) for r in runs)
            for k in STAGES
            if any(k in r["stages_s"] for r in runs)
        },
        "final_iteration_s": {
            k: statistics.median(r["final_iteration_s"].get(k, 0.0) for r in runs)
            for k in runs[0]["final_iteration_s"]
        },
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per setting (median reported)")
    ap.add_argument("--size", type=parse_size, default=(1280, 720), help="WxH of both views")
    ap.add_argument("--blur-px", type=float, default=30.0, help="largest blur, narrow lens")
    ap.add_argument(
        "--settings",
        nargs="+",
        default=["{}"],
        help="JSON object(s) of Settings fields; with several, the runs interleave (A B A B "
        "...) and each run's time is also given as a ratio to the first setting's run of "
        "the same round, so that the machine's swings cancel",
    )
    ap.add_argument("--json", default=None, help="also write the runs to this file")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--simulate-to", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.simulate_to:
        simulate_to(args.simulate_to, args.size, args.blur_px)
        return 0
    if args.child:
        print(json.dumps(child(args.child, args.blur_px, args.settings[0])))
        return 0
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    for text in args.settings:
        try:
            options = json.loads(text)
            if not isinstance(options, dict):
                raise ValueError
        except ValueError:
            ap.error(f"--settings must be JSON objects, got {text!r}")
        if options.get("allocator", "tuned") not in ("tuned", "default"):
            ap.error(f"--settings: allocator must be 'tuned' or 'default', got {text!r}")
    size = f"{args.size[0]}x{args.size[1]}"
    tmp = tempfile.TemporaryDirectory(prefix="bench_speed_")
    capture = str(Path(tmp.name) / "capture.pkl")
    t = time.perf_counter()
    sim = [sys.executable, __file__, "--simulate-to", capture, "--size", size]
    subprocess.run([*sim, "--blur-px", str(args.blur_px)], check=True)
    print(f"capture {size}, {args.blur_px:g} px simulated in {time.perf_counter() - t:.1f} s")
    runs = {text: [] for text in args.settings}
    ratios = {text: [] for text in args.settings[1:]}
    for i in range(args.repeat):
        for j, text in enumerate(args.settings):
            cmd = [
                sys.executable,
                __file__,
                "--child",
                capture,
                "--blur-px",
                str(args.blur_px),
                "--settings",
                text,
            ]
            out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True)
            run = json.loads(out.stdout.strip().splitlines()[-1])
            runs[text].append(run)
            ratio = ""
            if j > 0:
                ratios[text].append(run["wall_s"] / runs[args.settings[0]][i]["wall_s"])
                ratio = f" ({ratios[text][-1]:.2f}x the first setting's)"
            stages = ", ".join(f"{k} {v:.1f}" for k, v in run["stages_s"].items())
            print(
                f"run {i + 1}/{args.repeat} {text}: {run['wall_s']:.1f} s{ratio}, peak "
                f"{run['peak_rss_mb']:.0f} MB; stages (s, all scales): {stages}; host check "
                f"(one 1280x720 remap, before/after) {run['host_check_ms'][0]:.2f}/"
                f"{run['host_check_ms'][1]:.2f} ms",
                flush=True,
            )
    summary = []
    for text in args.settings:
        med = _median(runs[text])
        if text in ratios:
            med["wall_ratio_to_first"] = statistics.median(ratios[text])
        summary.append(
            {
                "size": args.size,
                "blur_px": args.blur_px,
                "settings": json.loads(text),
                "repeat": args.repeat,
                **med,
            }
        )
        print(json.dumps(summary[-1]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"runs": runs, "median": summary}, fh, indent=1)
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
