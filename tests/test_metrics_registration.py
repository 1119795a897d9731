"""Scores after registration: translation, rotation and pose (dualdeblur.metrics.registration)."""

import cv2
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.ndimage import shift as nd_shift

from dualdeblur.blur import LensBlur
from dualdeblur.camera import Lens
from dualdeblur.colour import grey
from dualdeblur.metrics import (
    align_pose,
    align_rotation,
    align_translation,
    psnr,
    psnr_aligned,
    psnr_pose_aligned,
    psnr_rotation_aligned,
)


def test_alignment_undoes_a_subpixel_translation():
    rng = np.random.default_rng(3)
    ref = gaussian_filter(rng.random((96, 128)), 2.0)
    moved = nd_shift(ref, (1.5, -2.0), order=1, mode="nearest")
    aligned, shift = align_translation(moved, ref)
    np.testing.assert_allclose(shift, (-1.5, 2.0), atol=0.15)
    assert psnr_aligned(moved, ref, border=6) > psnr(moved, ref, border=6) + 10
    assert psnr(aligned, ref, border=6) == pytest.approx(psnr_aligned(moved, ref, border=6))
    # colour images are aligned on their grey level, all channels alike
    rgb = np.stack([moved, moved, moved], axis=2)
    a3, s3 = align_translation(rgb, np.stack([ref] * 3, axis=2))
    np.testing.assert_allclose(s3, shift)
    np.testing.assert_allclose(a3[..., 1], aligned)
    # a peak beyond max_shift is not trusted: the image comes back as is
    far = nd_shift(ref, (0.0, 9.0), order=1, mode="nearest")
    same, s = align_translation(far, ref, max_shift=5)
    np.testing.assert_array_equal(s, 0)
    np.testing.assert_array_equal(same, far)
    with pytest.raises(ValueError, match=r"alignment needs equal shapes"):
        align_translation(ref, ref[:10])


def test_rotation_alignment_undoes_a_camera_rotation_that_a_translation_cannot():
    rng = np.random.default_rng(4)
    ref = gaussian_filter(rng.random((96, 128, 3)), (1.5, 1.5, 0)).astype(np.float32)
    lens = Lens.from_mm35(128, 96, 16.0)  # a wide lens: f ~ 0.56 of the width
    K = lens.K
    true = np.array([0.01, -0.02, 0.005])  # tilt, pan, roll (radians)
    R, _ = cv2.Rodrigues(true.reshape(3, 1))
    H = K @ R @ np.linalg.inv(K)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    moved = cv2.warpPerspective(ref, H, (128, 96), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    aligned, rotvec = align_rotation(moved, ref, K, border=10)
    np.testing.assert_allclose(rotvec, -true, atol=1e-3)  # the inverse rotation
    rot = psnr_rotation_aligned(moved, ref, K, border=10)
    assert rot == pytest.approx(psnr(aligned, ref, border=10))
    assert rot > psnr_aligned(moved, ref, border=10) + 5  # a translation is not enough
    # colour is registered on the channel mean (the channels of `ref` differ), every
    # channel moved alike (the metrics take the mean of the float64 image)
    _, grey_rotvec = align_rotation(
        grey(moved.astype(np.float64)), grey(ref.astype(np.float64)), K, border=10
    )
    np.testing.assert_array_equal(rotvec, grey_rotvec)
    # beyond max_shift (the centre moves ~1.3 px) it is not trusted: back as is
    same, r0 = align_rotation(moved, ref, K, border=10, max_shift=1.0)
    np.testing.assert_array_equal(r0, 0)
    np.testing.assert_array_equal(same, moved)
    with pytest.raises(ValueError, match=r"alignment needs equal shapes"):
        align_rotation(ref, ref[:10], K)
    with pytest.raises(ValueError, match=r"K must be a finite \(3, 3\) intrinsic matrix"):
        align_rotation(ref, ref, np.eye(2))
    with pytest.raises(ValueError, match=r"leaves nothing inside a 60-pixel border"):
        align_rotation(ref, ref, K, border=60)


def test_pose_alignment_undoes_a_pose_about_a_far_cor_that_a_rotation_cannot():
    rng = np.random.default_rng(4)
    ref = gaussian_filter(rng.random((96, 128, 3)), (1.5, 1.5, 0)).astype(np.float32)
    lens = Lens.from_mm35(128, 96, 16.0)
    K = lens.K
    depth = np.full((96, 128), 4.0, np.float32)
    depth[:, 40:90] = 0.5  # a near layer: parallax of the COR's translation
    cor = np.array([0.25, -0.2, 0.3])  # metres, as far as the unconstrained protocol draws
    true = np.array([0.01, -0.02, 0.005])
    # the view at pose `true` about the COR, as the simulator renders it (Eq. 4)
    op = LensBlur(lens, depth, true[None], np.ones(1), cor)
    moved = np.stack([op.forward(ref[..., i]) for i in range(3)], axis=2)
    aligned, rotvec = align_pose(moved, ref, K, depth=depth, cor=cor, border=10)
    np.testing.assert_allclose(rotvec, true, atol=1e-3)
    pose = psnr_pose_aligned(moved, ref, K, depth, cor, border=10)
    assert pose == pytest.approx(psnr(aligned, ref, border=10))
    rot = psnr(align_rotation(moved, ref, K, border=10)[0], ref, border=10)
    assert pose > rot + 2  # a homography misses the parallax
    # without a COR it is the rotation alignment
    np.testing.assert_array_equal(
        align_pose(moved, ref, K, border=10)[0], align_rotation(moved, ref, K, border=10)[0]
    )
    # beyond max_shift (the median pixel moves ~1.5 px) it is not trusted: back as is
    same, r0 = align_pose(moved, ref, K, depth=depth, cor=cor, border=10, max_shift=1.0)
    np.testing.assert_array_equal(r0, 0)
    np.testing.assert_array_equal(same, moved)
    with pytest.raises(ValueError, match=r"align_pose with a cor needs the reference's depth"):
        align_pose(moved, ref, K, cor=cor)
    with pytest.raises(ValueError, match=r"depth must be \(96, 128\) like the images"):
        align_pose(moved, ref, K, depth=depth[:10], cor=cor)
