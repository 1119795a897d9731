"""Tests for dualdeblur.data: bundled scenes and depth utilities."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage import data as skdata

from dualdeblur import data
from dualdeblur.data import (
    DEFAULT_DEPTH_RANGE,
    MOTORCYCLE_CALIBRATION,
    SCENES,
    depth_from_disparity,
    fill_depth,
    load_scene,
    rescale_depth,
)
from dualdeblur.io import read_disparity_png

# --------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------


def test_scene_list():
    assert "motorcycle" in SCENES
    assert len([n for n in SCENES if n.startswith("layers-")]) >= 2
    assert set(DEFAULT_DEPTH_RANGE) == set(SCENES)


@pytest.mark.parametrize("name", SCENES)
def test_every_scene_loads(name):
    s = load_scene(name)
    h, w = s.depth.shape
    assert s.name == name
    assert (h, w) == ((500, 741) if name == "motorcycle" else (500, 740))
    assert s.shape == (h, w)
    assert s.image.shape == (h, w, 3) and s.image.dtype == np.float32
    assert s.depth.dtype == np.float32
    assert s.valid.shape == (h, w) and s.valid.dtype == np.bool_
    assert 0.0 <= s.image.min() and s.image.max() <= 1.0
    assert np.all(np.isfinite(s.depth)) and np.all(s.depth > 0)
    near, far = DEFAULT_DEPTH_RANGE[name]
    assert s.depth.min() == pytest.approx(near, rel=1e-6)
    assert s.depth.max() == pytest.approx(far, rel=1e-6)
    # The description names the scene's source image.
    assert name.split("-")[-1] in s.description.lower()
    # Rich texture: no large flat image (each scene's mean horizontal grey
    # gradient is 0.026-0.031).
    grey = s.image.mean(axis=2)
    assert np.mean(np.abs(np.diff(grey, axis=1))) > 0.02


@pytest.mark.parametrize("name", SCENES)
def test_scene_is_deterministic(name):
    a, b = load_scene(name), load_scene(name)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.valid, b.valid)


@pytest.mark.parametrize("name", SCENES)
def test_custom_depth_range(name):
    s = load_scene(name, depth_range=(1.0, 5.0))
    assert s.depth.min() == pytest.approx(1.0, rel=1e-6)
    assert s.depth.max() == pytest.approx(5.0, rel=1e-6)
    # Depth order preserved (rescaling is monotone).
    ref = load_scene(name)
    order = np.argsort(ref.depth, axis=None, kind="stable")
    assert np.all(np.diff(s.depth.ravel()[order].astype(np.float64)) >= -1e-6)


def test_motorcycle_matches_source_and_disparity_order():
    s = load_scene("motorcycle")
    left, _, disp = skdata.stereo_motorcycle()
    assert s.image.shape == (500, 741, 3)
    np.testing.assert_allclose(s.image, left / 255.0, atol=1e-6)
    known = np.isfinite(disp)
    np.testing.assert_array_equal(s.valid, known)
    assert (~s.valid).mean() == pytest.approx(27226 / (500 * 741))  # the GT's holes
    # Higher disparity -> nearer, strictly monotone over the known pixels.
    d, z = disp[known], s.depth[known]
    order = np.argsort(d, kind="stable")
    dz = np.diff(z[order].astype(np.float64))
    dd = np.diff(d[order].astype(np.float64))
    assert np.all(dz[dd > 0] <= 0)
    assert z[np.argmax(d)] == pytest.approx(0.4, rel=1e-6)
    assert z[np.argmin(d)] == pytest.approx(1.6, rel=1e-6)


def test_motorcycle_calibration_is_the_documented_one():
    assert MOTORCYCLE_CALIBRATION["focal_px"] == 994.978
    assert MOTORCYCLE_CALIBRATION["baseline_m"] == 0.193001
    assert MOTORCYCLE_CALIBRATION["doffs_px"] == 31.086
    doc = skdata.stereo_motorcycle.__doc__
    assert "994.978px" in doc and "193.001mm" in doc and "31.086px" in doc


def test_layered_scenes_are_exact():
    s = load_scene("layers-coffee")
    assert s.valid.all()
    # Three constant/planar layers: the near disc is exactly 0.45 m.
    assert np.sum(s.depth == np.float32(0.45)) > 10_000
    assert np.sum(s.depth == np.float32(0.9)) > 10_000
    a = load_scene("layers-astronaut")
    assert a.valid.all()
    assert np.sum(a.depth == np.float32(0.5)) > 10_000


def test_load_scene_bad_name():
    with pytest.raises(ValueError, match=r"Unknown scene 'nope'.*motorcycle.*layers-coffee"):
        load_scene("nope")


@pytest.mark.parametrize(
    ("rng", "match"),
    [
        ((0.0, 1.0), "near must be > 0"),
        ((-1.0, 1.0), "near must be > 0"),
        ((2.0, 1.0), "far must be > near"),
        ((1.0, 1.0), "far must be > near"),
        ((1.0, np.inf), "finite"),
        ((np.nan, 1.0), "finite"),
        ((1.0,), "pair"),
    ],
)
def test_load_scene_bad_range(rng, match):
    with pytest.raises(ValueError, match=match):
        load_scene("layers-coffee", depth_range=rng)


def test_scene_rejects_unfilled_depth():
    s = load_scene("layers-coffee")
    depth = s.depth.copy()
    depth[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite and > 0"):
        data.Scene("x", s.image, depth, s.valid, "")


# --------------------------------------------------------------------------
# Depth utilities
# --------------------------------------------------------------------------


def test_depth_from_disparity_formula_and_unknowns():
    disp = np.array([[10.0, 20.0, 0.0], [np.inf, np.nan, -3.0]], dtype=np.float32)
    z = depth_from_disparity(disp, focal_px=1000.0, baseline_m=0.1, doffs_px=5.0)
    assert z.dtype == np.float32 and z.shape == (2, 3)
    np.testing.assert_allclose(z[0, :2], [100.0 / 15.0, 100.0 / 25.0], rtol=1e-6)
    assert np.all(np.isnan(z[0, 2:])) and np.all(np.isnan(z[1]))


def test_depth_from_disparity_negative_doffs_gives_nan_not_negative():
    z = depth_from_disparity(np.array([[2.0, 8.0]]), 100.0, 0.1, -5.0)
    assert np.isnan(z[0, 0]) and z[0, 1] == pytest.approx(10.0 / 3.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"focal_px": 0.0}, "focal_px must be finite and > 0"),
        ({"focal_px": np.nan}, "focal_px must be finite and > 0"),
        ({"baseline_m": -0.1}, "baseline_m must be finite and > 0"),
        ({"doffs_px": np.inf}, "doffs_px must be finite"),
    ],
)
def test_depth_from_disparity_bad_args(kwargs, match):
    args = {"focal_px": 100.0, "baseline_m": 0.1, "doffs_px": 0.0} | kwargs
    with pytest.raises(ValueError, match=match):
        depth_from_disparity(np.ones((3, 4)), **args)


def test_depth_from_disparity_bad_shape():
    with pytest.raises(ValueError, match=r"2-D \(H, W\)"):
        depth_from_disparity(np.ones((3, 4, 3)), 100.0, 0.1, 0.0)


def test_rescale_depth_hits_range_and_is_monotone():
    rng = np.random.default_rng(0)
    z = rng.uniform(2.0, 6.0, size=(48, 64)).astype(np.float32)
    z[5, 7] = np.nan
    out = rescale_depth(z, 0.5, 2.0)
    assert out.dtype == np.float32 and out.shape == z.shape
    assert np.isnan(out[5, 7])
    assert np.nanmin(out) == pytest.approx(0.5, rel=1e-6)
    assert np.nanmax(out) == pytest.approx(2.0, rel=1e-6)
    assert out.flat[np.nanargmin(z)] == pytest.approx(0.5, rel=1e-6)
    assert out.flat[np.nanargmax(z)] == pytest.approx(2.0, rel=1e-6)
    known = np.isfinite(z)
    order = np.argsort(z[known])
    assert np.all(np.diff(out[known][order].astype(np.float64)) >= 0)


def test_rescale_depth_is_affine_in_inverse_depth():
    z = np.array([[1.0, 2.0, 4.0]])
    out = rescale_depth(z, 1.0, 3.0).astype(np.float64)
    u, v = 1.0 / z[0], 1.0 / out[0]
    # Points equally spaced in inverse depth stay equally spaced.
    ratio = (v[1] - v[2]) / (v[0] - v[2])
    assert ratio == pytest.approx((u[1] - u[2]) / (u[0] - u[2]), rel=1e-6)


@pytest.mark.parametrize(
    ("depth", "near", "far", "match"),
    [
        (np.ones((2, 2)), 1.0, 2.0, "constant"),
        (np.full((2, 2), np.nan), 1.0, 2.0, "no finite pixel"),
        (np.array([[1.0, -1.0]]), 1.0, 2.0, "must be > 0"),
        (np.array([[1.0, 2.0]]), 2.0, 1.0, "far must be > near"),
        (np.array([[1.0, 2.0]]), 0.0, 1.0, "near must be > 0"),
    ],
)
def test_rescale_depth_errors(depth, near, far, match):
    with pytest.raises(ValueError, match=match):
        rescale_depth(depth, near, far)


def test_fill_depth_prefers_background_at_step_edge():
    nan = np.nan
    # Foreground (1 m) on the left, background (3 m) on the right, a hole
    # between them; a row with only a right neighbour; a row with nothing.
    z = np.array(
        [
            [1.0, 1.0, nan, nan, 3.0, 3.0],
            [3.0, nan, nan, 1.0, 1.0, 1.0],
            [nan, nan, 2.0, 2.0, 2.0, 2.0],
            [nan, nan, nan, nan, nan, nan],
        ]
    )
    filled, valid = fill_depth(z)
    assert filled.dtype == np.float32 and valid.dtype == np.bool_
    np.testing.assert_array_equal(valid, np.isfinite(z))
    np.testing.assert_array_equal(filled[valid], z[valid].astype(np.float32))
    np.testing.assert_array_equal(filled[0], [1, 1, 3, 3, 3, 3])
    np.testing.assert_array_equal(filled[1], [3, 3, 3, 1, 1, 1])
    np.testing.assert_array_equal(filled[2], [2, 2, 2, 2, 2, 2])
    # Empty row: nearest pixel of a filled row (2-D), i.e. the row above.
    np.testing.assert_array_equal(filled[3], filled[2])
    assert np.all(np.isfinite(filled))


def test_fill_depth_no_holes_is_identity():
    z = np.arange(1, 13, dtype=np.float32).reshape(3, 4)
    filled, valid = fill_depth(z)
    np.testing.assert_array_equal(filled, z)
    assert valid.all()


def test_fill_depth_errors():
    with pytest.raises(ValueError, match="no finite pixel"):
        fill_depth(np.full((3, 4), np.nan))
    with pytest.raises(ValueError, match="must be > 0"):
        fill_depth(np.array([[0.0, 1.0]]))
    with pytest.raises(ValueError, match="2-D"):
        fill_depth(np.ones(5))


# --------------------------------------------------------------------------
# Depth utilities on depth read from files
# --------------------------------------------------------------------------


def test_disparity_png_to_depth_pipeline(tmp_path):
    raw = np.array([[0, 10], [20, 40]], dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), raw)
    z = depth_from_disparity(read_disparity_png(tmp_path / "d.png"), 100.0, 0.2, 0.0)
    filled, valid = fill_depth(z)
    assert not valid[0, 0] and filled[0, 0] == pytest.approx(2.0)  # farther neighbour
    np.testing.assert_allclose(filled[1], [1.0, 0.5], rtol=1e-6)
