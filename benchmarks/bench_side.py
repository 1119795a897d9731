"""The tele's side: the placement fitted with the parallax on the right and the wrong side.

For phone-style captures (``dualdeblur.phonesim``, the tele 1 cm right of the
main, so its parallax points along ``-x``), fits the placement
(:func:`dualdeblur.solve.placement.fit_placement`) with ``baseline_direction``
``-x`` (right) and ``+x`` (wrong) and prints each fit's across-baseline rms and
pan error: the residual ratio is what ``dualdeblur.phone`` reads the side from
(``SIDE_RMS_RATIO``).

Usage::

    python benchmarks/bench_side.py [--seeds 0,1,2] [--scale 0.25]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from dualdeblur.data import load_scene
from dualdeblur.phone import read_photos
from dualdeblur.phonesim import simulate_phone, write_phone_capture
from dualdeblur.solve.placement import fit_placement


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="motorcycle,layers-coffee,layers-astronaut")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--scale", type=float, default=0.25)
    args = ap.parse_args(argv)
    for name in args.scenes.split(","):
        scene = load_scene(name)
        for seed in (int(v) for v in args.seeds.split(",")):
            cap = simulate_phone(scene.image, scene.depth, scale=args.scale, rng=seed)
            with tempfile.TemporaryDirectory() as tmp:
                folder = write_phone_capture(cap, Path(tmp) / "cap")
                pair = read_photos(folder / "tele.jpg", folder / "main.jpg")
            row = []
            for label, d in (("right", (-1.0, 0.0)), ("wrong", (1.0, 0.0))):
                p = fit_placement(
                    pair.tele, pair.main, focal_wide_px=cap.rig.wide.focal_px, baseline_direction=d
                )
                pan = np.degrees(p.rotation[1] - cap.rig.rotation[1])
                row.append(f"{label}: rms {p.rms_px:.3f} px, pan error {pan:+.3f} deg")
            print(f"{name} {seed}  " + "  |  ".join(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
