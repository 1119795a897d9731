import cv2
import numpy as np
import pytest
import skimage.color
import skimage.data

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens, Rig
from dualdeblur.solve.cor import bin_mask, estimate_cor, gradient_features


def _scene():
    a = cv2.resize(
        skimage.data.camera().astype(np.float32) / 255, (96, 64), interpolation=cv2.INTER_AREA
    )
    b = cv2.resize(
        skimage.color.rgb2gray(skimage.data.astronaut()).astype(np.float32),
        (96, 64),
        interpolation=cv2.INTER_AREA,
    )
    th = np.linspace(0, 1, 9)
    poses = np.c_[0.04 * th, 0.05 * th**1.5, 0.01 * th]
    w = np.full(9, 1 / 9)
    depth = np.full((64, 96), 2.0, np.float32)
    depth[:, :40] = 0.4
    depth[10:30, 60:90] = 0.8
    return {"narrow": a, "wide": b}, {"narrow": depth, "wide": depth}, poses, w


def _blurred_pair():
    """A rig with its COR at (5, 10, -15) cm and the two-layer scene blurred through it."""
    true = np.array([0.05, 0.10, -0.15])
    rig = Rig(
        Lens(96, 64, 100.0, name="narrow"),
        Lens(96, 64, 50.0, name="wide"),
        baseline=np.array([0.01, 0, 0]),
        cor=true,
    )
    lat, deps, poses, w = _scene()
    blur = {k: LensBlur.from_rig(rig, k, deps[k], poses, w).forward(lat[k]) for k in lat}
    return true, rig, lat, deps, poses, w, blur


def test_cor_step_recovers_the_cor_from_zero():
    true, rig, lat, deps, poses, w, blur = _blurred_pair()
    cor, info = estimate_cor(
        rig.with_cor([0, 0, 0]), lat, blur, deps, poses, {"narrow": w, "wide": w}
    )
    np.testing.assert_allclose(cor, true, atol=2e-3)
    assert info["cost"] < 1e-3 * info["cost_start"]


def test_cor_step_stays_in_its_box():
    true = np.array([0.0, 0.0, -0.9])
    rig = Rig(Lens(96, 64, 100.0, name="narrow"), Lens(96, 64, 50.0, name="wide"), cor=true)
    lat, deps, poses, w = _scene()
    blur = {k: LensBlur.from_rig(rig, k, deps[k], poses, w).forward(lat[k]) for k in lat}
    cor, _ = estimate_cor(
        rig.with_cor([0, 0, 0]), lat, blur, deps, poses, {"narrow": w, "wide": w}, bound=0.5
    )
    assert np.all(np.abs(cor) <= 0.5)


def test_features_and_bin_mask():
    rng = np.random.default_rng(0)
    img = rng.random((48, 64)).astype(np.float32)
    f = gradient_features(img)
    assert f.shape == (5, 48, 64)
    ramp = np.tile(np.arange(64, dtype=np.float32), (48, 1))
    g = gradient_features(ramp)
    np.testing.assert_allclose(g[0, 5:-5, 5:-5], 1.0, atol=1e-5)  # d/dx of a unit ramp
    np.testing.assert_allclose(g[2:, 5:-5, 5:-5], 0.0, atol=1e-5)
    m = bin_mask(f, bins=(4, 4), fraction=0.2)
    assert 0.15 < m.mean() < 0.25
    with pytest.raises(ValueError, match=r"fraction must be in \(0, 1\]"):
        bin_mask(f, fraction=0)
