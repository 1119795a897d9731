"""Magnitudes of the default shake model (numbers quoted in docs/trajectory.md).

Run from the repository root::

    PYTHONPATH=src python benchmarks/trajectory_stats.py [--seeds 200]

Lenses: the paper's Samsung S9+-like pair (thesis §5.5.2): narrow 52 mm
equivalent at 1280x720, wide 26 mm equivalent at half the resolution (640x360).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from dualdeblur.camera import Lens, Rig
from dualdeblur.poses import pose_grid
from dualdeblur.trajectory import mdf_from_trajectory, scale_to_blur, shake_trajectory

WINDOWS_S = (1 / 30, 1 / 15, 1 / 8, 1 / 4)


def _pct(x, q=(5, 50, 95)) -> str:
    return " / ".join(f"{v:.3g}" for v in np.percentile(x, q))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    args = ap.parse_args()
    seeds = range(args.seeds)

    narrow = Lens.from_mm35(1280, 720, 52.0, name="narrow")
    wide = Lens.from_mm35(640, 360, 26.0, name="wide")
    print(f"narrow: f = {narrow.focal_px:.1f} px, wide: f = {wide.focal_px:.1f} px")
    print(f"{args.seeds} seeds, duration 1 s, 1000 Hz; percentiles 5 / 50 / 95\n")

    trajs = [shake_trajectory(1.0, rng=s) for s in seeds]

    # angular speed and axis shares
    speed, rms = [], []
    for tr in trajs:
        w = np.degrees(tr.angular_velocity())
        speed.append(np.linalg.norm(w, axis=1))
        rms.append(np.sqrt(np.mean(w**2, axis=0)))
    speed = np.concatenate(speed)
    rms = np.array(rms)
    print(f"angular speed |omega| (deg/s):           {_pct(speed)}")
    print(f"RMS angular velocity x, y, z (deg/s):    {np.round(rms.mean(0), 2).tolist()}")

    # excursion from the identity pose in windows starting at 0
    for te in WINDOWS_S:
        deg, pn, pw = [], [], []
        for tr in trajs:
            p, _ = tr.poses_in((0.0, te))
            deg.append(np.degrees(np.max(np.hypot(p[:, 0], p[:, 1]))))
            for lens, out in ((narrow, pn), (wide, pw)):
                r = 0.5 * math.hypot(lens.width, lens.height)
                out.append(tr.extent_px((0.0, te), lens.focal_px, r))
        print(
            f"window 1/{round(1 / te)} s: pan/tilt excursion (deg) {_pct(deg)}; "
            f"extent_px narrow {_pct(pn)}, wide {_pct(pw)}"
        )

    # spectrum of the pose (pan/tilt), 1 s trajectories
    low, trem = [], []
    for tr in trajs:
        x = tr.rotvecs[:, :2] - tr.rotvecs[:, :2].mean(0)
        f = np.fft.rfftfreq(len(tr), tr.dt)
        P = np.sum(np.abs(np.fft.rfft(x * np.hanning(len(tr))[:, None], axis=0)) ** 2, axis=1)
        low.append(P[(f > 0) & (f <= 5)].sum() / P[1:].sum())
        v = tr.angular_velocity()[:, :2]
        Pv = np.sum(np.abs(np.fft.rfft(v - v.mean(0), axis=0)) ** 2, axis=1)
        trem.append(Pv[(f >= 8) & (f <= 12)].sum() / Pv[1:].sum())
    print(f"pose power below 5 Hz (fraction):        {_pct(low)}")
    print(f"angular-velocity power in 8-12 Hz:       {_pct(trem)}")

    # shape of the image path (narrow lens) in a 1/8 s window
    bend, tort = [], []
    for tr in trajs:
        p, _ = tr.poses_in((0.0, 1 / 8))
        xy = p[:, 1::-1] * narrow.focal_px  # (pan -> x, tilt -> y), pixels
        chord = xy[-1] - xy[0]
        L = np.linalg.norm(chord)
        rel = xy - xy[0]
        d = np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / L
        bend.append(d.max() / L)
        tort.append(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)) / L)
    print(f"1/8 s path: max deviation from chord / chord {_pct(bend)}")
    print(f"1/8 s path: path length / chord               {_pct(tort)}")

    # MDF of windows: disjoint vs overlapping, scaled to 20 px on the narrow lens
    rig = Rig(narrow, wide)
    grid = pose_grid(rig, 25.0, max_roll_px=10.0)
    l1_disj, l1_half = [], []
    for tr in trajs[:50]:
        tr = scale_to_blur(tr, (0.0, 0.1), narrow, 20.0)
        a = mdf_from_trajectory(tr, (0.0, 0.05), grid)
        b = mdf_from_trajectory(tr, (0.05, 0.1), grid)
        c = mdf_from_trajectory(tr, (0.025, 0.075), grid)
        l1_disj.append(np.abs(a - b).sum())
        l1_half.append(np.abs(a - c).sum())
    print("\nMDF L1 distance (max 2), 0.1 s scaled to 20 px on narrow, 50 seeds:")
    print(f"  disjoint halves [0, .05] vs [.05, .1]:  {_pct(l1_disj)}")
    print(f"  50 % overlap [0, .05] vs [.025, .075]:  {_pct(l1_half)}")


if __name__ == "__main__":
    main()
