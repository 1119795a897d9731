import numpy as np
import pytest

from dualdeblur.colour import DTYPE, grey


def test_grey_is_the_channel_mean_in_float32():
    rgb = np.array([[[0.3, 0.6, 0.9], [1.0, 0.0, 0.5]]], np.float64)  # (1, 2, 3)
    g = grey(rgb)
    assert g.dtype == DTYPE == np.float32 and g.shape == (1, 2)
    np.testing.assert_allclose(g, [[0.6, 0.5]], rtol=1e-6)


def test_a_grey_image_stays_as_it_is():
    g = np.arange(12, dtype=np.float64).reshape(3, 4) / 11
    np.testing.assert_array_equal(grey(g), g.astype(np.float32))


def test_grey_refuses_other_shapes():
    with pytest.raises(
        ValueError, match=r"image must be \(H, W\) or \(H, W, C\), got shape \(2, 2, 2, 3\)"
    ):
        grey(np.zeros((2, 2, 2, 3)))


def test_srgb_transfer_functions_invert_each_other_and_hit_known_values():
    from dualdeblur.colour import linear_to_srgb, srgb_to_linear

    v = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(v)), v, atol=1e-6)
    # mid-grey: sRGB 0.5 is 21.4 % linear light; the linear segment near black
    assert srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-5)
    assert srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92)
    assert linear_to_srgb(1.0) == pytest.approx(1.0) and linear_to_srgb(-1.0) == 0.0
    assert srgb_to_linear(np.zeros((2, 3, 3))).dtype == np.float32
