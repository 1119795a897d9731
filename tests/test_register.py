"""The registration primitive (dualdeblur.solve.register)."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.ndimage import shift as nd_shift

from dualdeblur import metrics
from dualdeblur.colour import grey
from dualdeblur.solve.register import MAX_ALIGN_SHIFT_PX, align_translation, translation_shift


@pytest.fixture(scope="module")
def ref():
    """A smooth random texture, 96x128 (asymmetric), float64."""
    return gaussian_filter(np.random.default_rng(3).random((96, 128)), 2.0)


def test_integer_circular_shift_is_found_exactly(ref):
    moved = np.roll(ref, (3, -5), axis=(0, 1))  # content 3 rows down, 5 columns left
    np.testing.assert_array_equal(translation_shift(moved, ref), (-3.0, 5.0))
    aligned, shift = align_translation(moved, ref)
    np.testing.assert_array_equal(shift, (-3.0, 5.0))
    inner = (slice(5, -5), slice(5, -5))  # away from the wrapped and replicated edges
    np.testing.assert_allclose(aligned[inner], ref[inner], atol=1e-12)


def test_undoes_a_subpixel_translation(ref):
    moved = nd_shift(ref, (1.5, -2.0), order=1, mode="nearest")
    aligned, shift = align_translation(moved, ref)
    np.testing.assert_allclose(shift, (-1.5, 2.0), atol=0.15)
    # the shift is applied bilinearly with replicated edges, as scipy does
    np.testing.assert_array_equal(aligned, nd_shift(moved, shift, order=1, mode="nearest"))
    inner = (slice(6, -6), slice(6, -6))
    before = np.abs(moved - ref)[inner].max()
    assert np.abs(aligned - ref)[inner].max() < 0.2 * before


def test_identical_images_give_no_shift(ref):
    np.testing.assert_array_equal(translation_shift(ref, ref), (0.0, 0.0))
    aligned, shift = align_translation(ref.astype(np.float32), ref)
    np.testing.assert_array_equal(shift, (0.0, 0.0))
    assert aligned.dtype == np.float64
    np.testing.assert_array_equal(aligned, ref.astype(np.float32))


def test_a_peak_beyond_max_shift_is_not_trusted(ref):
    far = np.roll(ref, (0, 9), axis=(0, 1))
    np.testing.assert_array_equal(translation_shift(far, ref), (0.0, -9.0))
    same, shift = align_translation(far, ref, max_shift=5)
    np.testing.assert_array_equal(shift, (0.0, 0.0))
    np.testing.assert_array_equal(same, far)
    # the limit holds per axis: 4 px on each (5.7 px in all) is trusted at max_shift = 5
    diagonal = np.roll(ref, (4, 4), axis=(0, 1))
    np.testing.assert_array_equal(translation_shift(diagonal, ref, max_shift=5), (-4.0, -4.0))
    assert MAX_ALIGN_SHIFT_PX == 10.0
    beyond = np.roll(ref, (11, 0), axis=(0, 1))
    np.testing.assert_array_equal(translation_shift(beyond, ref), (0.0, 0.0))


def test_colour_is_registered_on_the_channel_mean(ref):
    moved = nd_shift(ref, (1.5, -2.0), order=1, mode="nearest")
    rgb_ref = np.stack([ref, 0.5 * ref, 1.0 - ref], axis=2)
    rgb = np.stack([moved, 0.5 * moved, 1.0 - moved], axis=2)
    shift = translation_shift(rgb, rgb_ref)
    expected = translation_shift(grey(rgb).astype(np.float64), grey(rgb_ref).astype(np.float64))
    np.testing.assert_array_equal(shift, expected)
    aligned, applied = align_translation(rgb, rgb_ref)
    np.testing.assert_array_equal(applied, shift)
    for c in range(3):  # every channel shifted alike
        np.testing.assert_array_equal(
            aligned[..., c], nd_shift(rgb[..., c], shift, order=1, mode="nearest")
        )


def test_unequal_shapes(ref):
    with pytest.raises(ValueError, match=r"alignment needs equal shapes, got \(96, 128\) and"):
        align_translation(ref, ref[:10])
    with pytest.raises(ValueError, match=r"alignment needs equal shapes, got \(10, 128\) and"):
        translation_shift(ref[:10], ref)


def test_metrics_re_exports_the_primitive():
    assert metrics.align_translation is align_translation
    assert metrics.MAX_ALIGN_SHIFT_PX == MAX_ALIGN_SHIFT_PX
