"""Tests of :mod:`dualdeblur.solve.placement` on rendered tele / main pairs.

A pair is rendered from a bundled scene: the wide ("main") view is the scene
resized to 640 x 480 (26 mm-equivalent focal length), the narrow ("tele") view,
also 640 x 480, sees it through ``H = K_n R K_w^-1`` (``s = 2``, a rotation of
0.78 deg about a mixed axis) plus the parallax ``f_n b / Z`` of the scene's depth
along the baseline ``R (b, 0, 0)``, the tele lens beside the main lens, turned by
``R`` (backward mapping with ``cv2.remap``, the depth looked up at the target's
source pixel). Blurred pairs: a 15 px line kernel on both views, in
different directions.

Measured errors of these pairs (the limits below leave a margin; pan = rotation
about y, the weakly identified axis, see the module docstring):

* sharp, with or without parallax: s < 0.01 %, tilt / roll < 0.002 deg, pan
  < 0.025 deg, offset < 0.25 px;
* 5 px blur: pan < 0.02 deg, roll < 0.005 deg, the rest as sharp;
* 15 px blur (2.3 % of the image width) in two directions 90 deg apart (a
  phone's lenses share one motion; this pair does not): s < 0.06 %, tilt
  < 0.01 deg, roll < 0.04 deg, pan up to 0.38 deg (offset x up to 3.2 px): the pan is not
  identified to 0.05 deg at that blur, so it is tested to 1 deg and the
  offset's x to the matching 8 px.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dualdeblur.data import load_scene
from dualdeblur.solve.placement import (
    MIN_COVERAGE,
    Placement,
    PlacementError,
    fit_placement,
    placement_homography,
)

HW = (480, 640)
F_W = 26.0 / math.hypot(36.0, 24.0) * math.hypot(*HW)  # 26 mm equivalent, 480.7 px
RATIO = 2.0
ROT = np.radians([0.4, -0.6, 0.3])
BASELINE_M = 0.01


def _K(f, hw):
    return np.array([[f, 0.0, (hw[1] - 1) / 2], [0.0, f, (hw[0] - 1) / 2], [0.0, 0.0, 1.0]])


def _line_kernel(length, angle_deg):
    k = np.zeros((length, length), np.float32)
    c = (length - 1) / 2
    a = math.radians(angle_deg)
    for t in np.linspace(-c, c, 4 * length):
        k[int(round(c + t * math.sin(a))), int(round(c + t * math.cos(a)))] = 1.0
    return k / k.sum()


@functools.cache
def _scene(name):
    sc = load_scene(name)
    return sc.image, sc.depth


@functools.cache
def render(name, rotvec=tuple(ROT), baseline_m=0.0, blur=0, field=1.0):
    """(narrow, wide, H, true offset, parallax) of a scene (module docstring)."""
    image, depth = _scene(name)
    hs, ws = depth.shape
    k = min(hs / HW[0], ws / HW[1]) * field  # scene px per wide px
    cs = np.array([(ws - 1) / 2, (hs - 1) / 2])
    cw = np.array([(HW[1] - 1) / 2, (HW[0] - 1) / 2])

    def remap(a, p, interp):
        p = ((p - cw) * k + cs).astype(np.float32)
        return cv2.remap(a, p[..., 0], p[..., 1], interp, borderMode=cv2.BORDER_REFLECT)

    yy, xx = np.mgrid[0 : HW[0], 0 : HW[1]].astype(np.float64)
    grid = np.stack([xx, yy], -1)
    wide = remap(image, grid, cv2.INTER_LINEAR)
    R = Rotation.from_rotvec(np.asarray(rotvec)).as_matrix()
    H = _K(RATIO * F_W, HW) @ R @ np.linalg.inv(_K(F_W, HW))
    Hi = np.linalg.inv(H)

    def back(q):
        h = q @ Hi[:, :2].T + Hi[:, 2]
        return h[..., :2] / h[..., 2:3]

    xw = back(grid)
    along = R[:2, 0] / np.hypot(*R[:2, 0])  # the baseline R (b, 0, 0) in the tele photo
    par = np.zeros(HW)
    for _ in range(3 if baseline_m else 0):
        par = RATIO * F_W * baseline_m / remap(depth, xw, cv2.INTER_NEAREST)
        xw = back(grid - par[..., None] * along)
    narrow = remap(image, xw, cv2.INTER_LINEAR)
    if blur:
        narrow = cv2.filter2D(narrow, -1, _line_kernel(blur, 110.0), borderType=cv2.BORDER_REFLECT)
        wide = cv2.filter2D(wide, -1, _line_kernel(blur, 20.0), borderType=cv2.BORDER_REFLECT)
    offset = back(np.array([(HW[1] - 1) / 2, (HW[0] - 1) / 2])) - cw
    return narrow, wide, H, offset, par


def _errors(p: Placement, offset, rotvec=ROT):
    return (
        100 * abs(p.focal_ratio / RATIO - 1),
        np.abs(np.degrees(p.rotation - rotvec)),
        np.abs(p.offset_px - offset),
    )


@pytest.mark.parametrize("baseline_m", [0.0, BASELINE_M])
@pytest.mark.parametrize("name", ["layers-coffee", "motorcycle"])
def test_sharp_pair_is_recovered(name, baseline_m):
    narrow, wide, _, offset, par = render(name, baseline_m=baseline_m)
    if baseline_m:
        assert par.min() > 4 and par.max() > 20  # a real parallax, 4-25 px
    p = fit_placement(narrow, wide, focal_wide_px=F_W, focal_ratio_guess=2.1)
    ds, drot, doff = _errors(p, offset)
    assert ds < 1.0
    assert np.all(drot < 0.05), drot  # the pan too: measured < 0.025 deg
    assert np.all(doff < 2.0), doff
    assert p.n_inliers > 300 and p.n_dense > 1000
    assert p.n_inliers <= p.n_matches
    assert p.rms_px < 0.5 and p.coverage > 0.9


def test_mild_blur_pair_is_recovered():
    narrow, wide, _, offset, _ = render("layers-coffee", baseline_m=BASELINE_M, blur=5)
    ds, drot, doff = _errors(fit_placement(narrow, wide, focal_wide_px=F_W), offset)
    assert ds < 1.0
    assert np.all(drot < 0.05), drot
    assert np.all(doff < 2.0), doff


@pytest.mark.parametrize("baseline_m", [0.0, BASELINE_M])
@pytest.mark.parametrize("name", ["layers-coffee", "motorcycle"])
def test_blurred_pair_is_recovered_but_its_pan_only_roughly(name, baseline_m):
    narrow, wide, _, offset, _ = render(name, baseline_m=baseline_m, blur=15)
    p = fit_placement(narrow, wide, focal_wide_px=F_W)
    ds, drot, doff = _errors(p, offset)
    assert ds < 1.0
    assert drot[0] < 0.05, drot  # tilt
    assert drot[2] < 0.1, drot  # roll: measured up to 0.04 deg
    assert drot[1] < 1.0, drot  # pan: measured up to 0.4 deg
    assert doff[1] < 2.0 and doff[0] < 8.0, doff


def test_homography_of_the_placement():
    narrow, wide, H, _, _ = render("motorcycle", baseline_m=BASELINE_M)
    p = fit_placement(narrow, wide, focal_wide_px=F_W)
    Hp = placement_homography(p, narrow.shape, wide.shape, F_W)
    pts = np.array([[0.0, 0.0, 1.0], [639, 0, 1], [320, 240, 1], [0, 479, 1], [639, 479, 1]])
    a, b = pts @ Hp.T, pts @ H.T
    assert np.max(np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:])) < 1.0
    exact = Placement(RATIO, ROT, np.zeros(2), 0, 0, 0.0, 1.0)
    np.testing.assert_allclose(placement_homography(exact, HW, (*HW, 3), F_W), H, rtol=1e-12)


def test_vertical_baseline():
    """Transposed images: the parallax is along +y, the weak axis is now x."""
    narrow, wide, _, offset, _ = render("layers-coffee", baseline_m=BASELINE_M)
    narrow, wide = narrow.transpose(1, 0, 2), wide.transpose(1, 0, 2)
    rotvec = -ROT[[1, 0, 2]]  # the swap of x and y is a reflection: R' = P R P
    p = fit_placement(narrow, wide, focal_wide_px=F_W, baseline_direction=(0.0, 1.0))
    ds, drot, doff = _errors(p, offset[::-1], rotvec)
    assert ds < 1.0 and np.all(drot < 0.05) and np.all(doff < 2.0), (ds, drot, doff)


def test_downscaled_matching_keeps_full_resolution_units():
    narrow, wide, _, offset, _ = render("motorcycle", baseline_m=BASELINE_M)
    p = fit_placement(narrow, wide, focal_wide_px=F_W, max_side_px=320)
    ds, drot, doff = _errors(p, offset)
    assert ds < 1.0 and np.all(drot < 0.05) and np.all(doff < 2.0), (ds, drot, doff)


def test_different_scenes_do_not_match():
    narrow = render("motorcycle")[0]
    wide = render("layers-coffee")[1]
    with pytest.raises(PlacementError, match="do not show the same scene"):
        fit_placement(narrow, wide, focal_wide_px=F_W)


def test_swapped_photos():
    narrow, wide = render("layers-coffee", baseline_m=BASELINE_M)[:2]
    with pytest.raises(PlacementError, match="swapped"):
        fit_placement(wide, narrow, focal_wide_px=F_W)


def test_wrong_exif_ratio_names_both():
    narrow, wide = render("layers-coffee")[:2]
    with pytest.raises(PlacementError, match="EXIF") as err:
        fit_placement(narrow, wide, focal_wide_px=F_W, focal_ratio_guess=3.5)
    assert "3.50" in str(err.value) and "2.00" in str(err.value)


def test_tele_outside_the_main_view():
    """A tele turned 25 deg: its right part sees the scene beyond the main photo."""
    narrow, wide = render("layers-coffee", rotvec=(0.0, math.radians(-25.0), 0.0), field=0.6)[:2]
    with pytest.raises(PlacementError, match="not inside"):
        fit_placement(narrow, wide, focal_wide_px=F_W)


def test_low_coverage_is_unreliable():
    narrow, wide = render("motorcycle")[:2]
    flat = np.full_like(narrow, narrow.mean())
    flat[:120, :160] = narrow[:120, :160]  # texture in one corner: 1/16 of the photo
    with pytest.raises(PlacementError, match="unreliable") as err:
        fit_placement(flat, wide, focal_wide_px=F_W)
    assert f"{100 * MIN_COVERAGE:.0f} %" in str(err.value)


def test_same_seed_same_result():
    narrow, wide = render("motorcycle", baseline_m=BASELINE_M, blur=15)[:2]
    a = fit_placement(narrow, wide, focal_wide_px=F_W, rng=3)
    b = fit_placement(narrow, wide, focal_wide_px=F_W, rng=np.random.default_rng(3))
    for field in ("focal_ratio", "n_matches", "n_inliers", "rms_px", "coverage", "n_dense"):
        assert getattr(a, field) == getattr(b, field), field
    np.testing.assert_array_equal(a.rotation, b.rotation)
    np.testing.assert_array_equal(a.offset_px, b.offset_px)
    assert not a.rotation.flags.writeable


def test_feature_matches_alone():
    narrow, wide, _, offset, _ = render("layers-coffee", baseline_m=BASELINE_M)
    p = fit_placement(narrow, wide, focal_wide_px=F_W, dense=False)
    ds, drot, doff = _errors(p, offset)
    assert p.n_dense == 0
    assert ds < 1.0 and np.all(drot < 0.05), drot  # pan measured 0.022 deg


@pytest.mark.parametrize(
    "kwargs, exc",
    [
        (dict(focal_wide_px=0.0), ValueError),
        (dict(focal_wide_px="480"), TypeError),
        (dict(focal_wide_px=F_W, baseline_direction=(0.0, 0.0)), ValueError),
        (dict(focal_wide_px=F_W, max_side_px=10), ValueError),
        (dict(focal_wide_px=F_W, rng="seed"), TypeError),
        (dict(focal_wide_px=F_W, focal_ratio_guess=-2.0), ValueError),
    ],
)
def test_bad_arguments(kwargs, exc):
    narrow, wide = render("layers-coffee")[:2]
    with pytest.raises(exc):
        fit_placement(narrow, wide, **kwargs)


def test_bad_images():
    narrow, wide = render("layers-coffee")[:2]
    with pytest.raises(ValueError, match="image"):
        fit_placement(narrow[None], wide, focal_wide_px=F_W)
    with pytest.raises(TypeError, match="float"):
        fit_placement((narrow * 255).astype(np.uint8), wide, focal_wide_px=F_W)
    bad = wide.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fit_placement(narrow, bad, focal_wide_px=F_W)
