"""Accuracy and speed of the tele-in-main placement (`fit_placement`).

For each bundled scene (``--scene``) and seed (``0 .. --seeds - 1``) a pair is
rendered from the scene's image and depth: the wide ("main") view is the
scene resized to ``--wide`` (centre crop to its aspect), focal length the
26 mm-equivalent one (``26 / 43.27 x`` the image diagonal, px); the narrow
("tele") view, of size ``--size``, sees it through ``H = K_n R K_w^-1`` with a
random focal ratio ``s`` in ``[--ratio-min, --ratio-max]`` and a random rotation
``R`` (uniform direction, angle uniform in ``[0, --max-deg]``), plus the
parallax ``f_n b_x / Z`` along +x of a baseline ``b = (--baseline, 0, 0)`` m
at the scene's depth ``Z`` (backward mapping: the depth is looked up at the
target's source pixel, three fixed-point steps). Both views are rendered with
``cv2.remap`` (bilinear) from the scene image. ``--blur L`` blurs both views
with an ``L``-pixel line kernel (centred, odd ``L``) in a random direction per
view.

Errors: focal ratio (%), rotation per axis (deg; x = tilt, y = pan, z = roll),
offset of the narrow centre in the wide view (px), plus the fit's across-
baseline rms (narrow px), inliers, dense correspondences and the time (s).
The last line is the maximum of each absolute error. The pan is the weakly
identified parameter (it shifts x like a constant parallax; only its keystone
in y identifies it): see the module docstring of
:mod:`dualdeblur.solve.placement`.

Usage::

    python benchmarks/bench_placement.py [--seeds 5] [--size 1008x756] [--wide 1008x756]
        [--blur 0] [--baseline 0.01] [--max-deg 1] [--max-side 1200] [--no-dense]
        [--scene motorcycle layers-coffee layers-astronaut] [--json rows.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dualdeblur.data import SCENES, load_scene
from dualdeblur.solve.placement import PlacementError, fit_placement

#: Diagonal of the 36 x 24 mm frame of 35 mm-equivalent focal lengths (mm).
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)


def _size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(H, W)``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WxH, e.g. 1008x756, got {text!r}"
        ) from None
    return h, w


def intrinsics(f: float, hw: tuple[int, int]) -> np.ndarray:
    """``K`` with the principal point at the image centre."""
    return np.array([[f, 0.0, (hw[1] - 1) / 2], [0.0, f, (hw[0] - 1) / 2], [0.0, 0.0, 1.0]])


def line_kernel(length: int, angle_deg: float) -> np.ndarray:
    """A centred line PSF of odd ``length`` px at ``angle_deg`` (x towards y), sum 1."""
    k = np.zeros((length, length), np.float32)
    c = (length - 1) / 2
    a = math.radians(angle_deg)
    for t in np.linspace(-c, c, 4 * length):
        k[int(round(c + t * math.sin(a))), int(round(c + t * math.cos(a)))] = 1.0
    return k / k.sum()


def render_pair(
    image,
    depth,
    *,
    wide_hw,
    narrow_hw,
    focal_wide_px,
    ratio,
    rotvec,
    baseline_m=0.0,
    field=1.0,
    shift_px=(0.0, 0.0),
    blur=(0, 0.0, 0.0),
):
    """Render a (narrow, wide) pair of a scene with a known placement.

    Parameters
    ----------
    image : (Hs, Ws, 3) float32, depth : (Hs, Ws) float32 metres
        The scene.
    wide_hw, narrow_hw : (H, W)
    focal_wide_px, ratio : float
        ``f_w`` and ``s = f_n / f_w``.
    rotvec : (3,) radians
    baseline_m : float
        ``b_x`` of a baseline along +x: parallax ``f_n b_x / Z`` along +x.
    field : float
        The wide view spans this fraction of the scene (< 1 leaves scene
        outside the wide view).
    shift_px : (2,) wide px
        The wide view's window moved by this within the scene.
    blur : (length, narrow angle, wide angle)
        Line-kernel blur of both views (length 0: none).

    Returns
    -------
    narrow, wide : float32 images; H : (3, 3) infinite-depth homography;
    offset : (2,) the true offset_px; parallax : (narrow H, W) px.
    """
    hs, ws = depth.shape
    k = min(hs / wide_hw[0], ws / wide_hw[1]) * field  # scene px per wide px
    cs = np.array([(ws - 1) / 2, (hs - 1) / 2])
    cw = np.array([(wide_hw[1] - 1) / 2, (wide_hw[0] - 1) / 2])

    def to_scene(p):
        return ((p - cw + np.asarray(shift_px)) * k + cs).astype(np.float32)

    def remap(a, p, interp):
        return cv2.remap(a, p[..., 0], p[..., 1], interp, borderMode=cv2.BORDER_REFLECT)

    yy, xx = np.mgrid[0 : wide_hw[0], 0 : wide_hw[1]].astype(np.float64)
    wide = remap(image, to_scene(np.stack([xx, yy], -1)), cv2.INTER_LINEAR)
    R = Rotation.from_rotvec(np.asarray(rotvec, np.float64)).as_matrix()
    f_n = ratio * focal_wide_px
    H = intrinsics(f_n, narrow_hw) @ R @ np.linalg.inv(intrinsics(focal_wide_px, wide_hw))
    Hi = np.linalg.inv(H)

    def back(q):
        h = q @ Hi[:, :2].T + Hi[:, 2]
        return h[:, :2] / h[:, 2:3]

    yy, xx = np.mgrid[0 : narrow_hw[0], 0 : narrow_hw[1]].astype(np.float64)
    y = np.stack([xx, yy], -1).reshape(-1, 2)
    xw = back(y)
    par = np.zeros(len(y))
    if baseline_m:
        for _ in range(3):
            p = to_scene(xw).reshape(*narrow_hw, 2)
            z = remap(depth, p, cv2.INTER_NEAREST).reshape(-1).astype(np.float64)
            par = f_n * baseline_m / z
            xw = back(y - np.stack([par, np.zeros_like(par)], 1))
    narrow = remap(image, to_scene(xw).reshape(*narrow_hw, 2), cv2.INTER_LINEAR)
    length, a_n, a_w = blur
    if length:
        narrow = cv2.filter2D(narrow, -1, line_kernel(length, a_n), borderType=cv2.BORDER_REFLECT)
        wide = cv2.filter2D(wide, -1, line_kernel(length, a_w), borderType=cv2.BORDER_REFLECT)
    offset = back(np.array([[(narrow_hw[1] - 1) / 2, (narrow_hw[0] - 1) / 2]]))[0] - cw
    return narrow, wide, H, offset, par.reshape(narrow_hw)


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.split("\nUsage::")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--scene", nargs="+", default=list(SCENES), choices=SCENES)
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1 (default 5)")
    ap.add_argument("--size", type=_size, default=(756, 1008), help="tele size WxH (1008x756)")
    ap.add_argument("--wide", type=_size, default=(756, 1008), help="main size WxH (1008x756)")
    ap.add_argument("--blur", type=int, default=0, help="line blur length, px (odd; 0: none)")
    ap.add_argument("--baseline", type=float, default=0.01, help="b_x, m (0.01; 0: no parallax)")
    ap.add_argument("--max-deg", type=float, default=1.0, help="largest rotation angle, deg (1)")
    ap.add_argument("--ratio-min", type=float, default=1.8, help="smallest focal ratio s")
    ap.add_argument("--ratio-max", type=float, default=2.2, help="largest focal ratio s")
    ap.add_argument("--max-side", type=int, default=1200, help="max_side_px (1200)")
    ap.add_argument("--no-dense", action="store_true", help="feature matches alone")
    ap.add_argument("--json", default=None, help="write every row to this file")
    args = ap.parse_args(argv)
    if args.blur and args.blur % 2 == 0:
        ap.error("--blur must be odd (an even line kernel shifts the image by half a pixel)")
    f_w = 26.0 / FULL_FRAME_DIAGONAL_MM * math.hypot(*args.wide)
    print(
        f"tele {args.size[1]}x{args.size[0]}, main {args.wide[1]}x{args.wide[0]}, "
        f"f_w {f_w:.1f} px, blur {args.blur} px, baseline {args.baseline} m, rotation <= "
        f"{args.max_deg} deg, s in [{args.ratio_min}, {args.ratio_max}], max_side_px "
        f"{args.max_side}, dense {not args.no_dense}"
    )
    head = (
        f"{'scene':16s} {'seed':>4s} {'s':>5s} {'|R| deg':>7s} {'par px':>11s} "
        f"{'ds %':>7s} {'dRx deg':>8s} {'dRy deg':>8s} {'dRz deg':>8s} {'dox px':>7s} "
        f"{'doy px':>7s} {'rms px':>6s} {'inl':>5s} {'dense':>5s} {'s':>5s}"
    )
    print(head)
    rows = []
    for name in args.scene:
        sc = load_scene(name)
        for seed in range(args.seeds):
            rng = np.random.default_rng(seed)
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            rotvec = axis * math.radians(rng.uniform(0.0, args.max_deg))
            ratio = float(rng.uniform(args.ratio_min, args.ratio_max))
            blur = (args.blur, *rng.uniform(0.0, 180.0, 2))
            n, w, _, offset, par = render_pair(
                sc.image,
                sc.depth,
                wide_hw=args.wide,
                narrow_hw=args.size,
                focal_wide_px=f_w,
                ratio=ratio,
                rotvec=rotvec,
                baseline_m=args.baseline,
                blur=blur,
            )
            t0 = time.perf_counter()
            try:
                p = fit_placement(
                    n, w, focal_wide_px=f_w, max_side_px=args.max_side, dense=not args.no_dense
                )
            except PlacementError as e:
                print(f"{name:16s} {seed:4d} failed: {e}")
                rows.append(dict(scene=name, seed=seed, error=str(e)))
                continue
            dt = time.perf_counter() - t0
            drot = np.degrees(p.rotation - rotvec)
            doff = p.offset_px - offset
            row = dict(
                scene=name,
                seed=seed,
                ratio=ratio,
                rot_deg=float(np.degrees(np.linalg.norm(rotvec))),
                parallax_px=[float(par.min()), float(par.max())],
                ratio_err_pct=100.0 * (p.focal_ratio / ratio - 1.0),
                rot_err_deg=drot.tolist(),
                offset_err_px=doff.tolist(),
                rms_px=p.rms_px,
                n_inliers=p.n_inliers,
                n_dense=p.n_dense,
                time_s=dt,
            )
            rows.append(row)
            print(
                f"{name:16s} {seed:4d} {ratio:5.2f} {row['rot_deg']:7.3f} "
                f"{par.min():5.1f}-{par.max():5.1f} {row['ratio_err_pct']:+7.3f} "
                f"{drot[0]:+8.4f} {drot[1]:+8.4f} {drot[2]:+8.4f} {doff[0]:+7.2f} "
                f"{doff[1]:+7.2f} {p.rms_px:6.2f} {p.n_inliers:5d} {p.n_dense:5d} {dt:5.2f}",
                flush=True,
            )
    ok = [r for r in rows if "error" not in r]
    if ok:
        m = lambda f: max(abs(np.asarray(r[f], float)) for r in ok)  # noqa: E731
        rot = np.max([np.abs(r["rot_err_deg"]) for r in ok], axis=0)
        off = np.max([np.abs(r["offset_err_px"]) for r in ok], axis=0)
        print(
            f"{'max |error|':16s} {'':4s} {'':5s} {'':7s} {'':11s} {m('ratio_err_pct'):7.3f} "
            f"{rot[0]:8.4f} {rot[1]:8.4f} {rot[2]:8.4f} {off[0]:7.2f} {off[1]:7.2f} "
            f"{m('rms_px'):6.2f} {'':5s} {'':5s} {max(r['time_s'] for r in ok):5.2f}"
        )
    print(f"{len(rows) - len(ok)} of {len(rows)} fits failed")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
