"""False alarms and detections of the checks of a pair against its rig (`check_pair`).

For every bench capture (``make_capture``: 3 scenes x N-N, N-W, W-W, or the
unconstrained protocol's narrow-wide, at ``--size``; scenes enlarged above
370x250) the checks run on the capture as it is (any finding is a false
alarm) and on two corrupted copies: the baseline negated, and, for a
narrow-wide capture whose views are of one size, the two images swapped (a
check that finds nothing there is a miss). Prints every false alarm and
miss, then the counts and the mean time of a check.

Usage::

    python benchmarks/bench_checks.py [--size 370x250] [--seeds 0,1,2,3]
        [--protocols standard,unconstrained]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from dualdeblur.bench import make_capture
from dualdeblur.data import SCENES, load_scene
from dualdeblur.pipeline import check_pair

CONFIGS = ("narrow-narrow", "narrow-wide", "wide-wide")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="370x250", help="WxH of the views")
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--protocols", default="standard,unconstrained")
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    alarms = misses = detections = n = 0
    seconds = 0.0
    for protocol in args.protocols.split(","):
        configs = CONFIGS if protocol == "standard" else ("narrow-wide",)
        for scene in SCENES:
            for config in configs:
                for seed in (int(s) for s in args.seeds.split(",")):
                    kw = {"config": config} if protocol == "standard" else {"protocol": protocol}
                    cap = make_capture(
                        load_scene(scene), seed=seed, size=size, enlarge=size[0] > 370, **kw
                    )
                    where = f"{protocol} {scene} {config} seed {seed}"
                    t = time.perf_counter()
                    found = check_pair(cap.narrow, cap.wide, cap.rig)
                    seconds += time.perf_counter() - t
                    n += 1
                    if found:
                        alarms += 1
                        print(f"false alarm: {where}: {found}")
                    bad = {
                        "negated baseline": (
                            cap.narrow,
                            cap.wide,
                            replace(cap.rig, baseline=-cap.rig.baseline),
                        )
                    }
                    rig = cap.rig
                    if (
                        cap.narrow.shape == cap.wide.shape
                        and rig.narrow.focal_px != rig.wide.focal_px
                    ):
                        bad["swapped images"] = (cap.wide, cap.narrow, rig)
                    for what, pair in bad.items():
                        if check_pair(*pair):
                            detections += 1
                        else:
                            misses += 1
                            print(f"missed ({what}): {where}")
    print(
        f"{n} captures at {args.size}: {alarms} false alarms; {detections} detections, "
        f"{misses} misses; {1e3 * seconds / max(n, 1):.0f} ms a check"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
