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
