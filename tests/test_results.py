import numpy as np

from dualdeblur.io import read_image, write_image
from dualdeblur.results import depth_mm_image


def test_depth_mm_image_holds_millimetres_in_a_16_bit_png(tmp_path):
    z = np.array([[0.4004, 1.5, np.inf], [np.nan, 70.0, 0.0]], np.float32)
    img = depth_mm_image(z)
    assert img.min() >= 0 and img.max() <= 1
    path = write_image(tmp_path / "d.png", img, bit_depth=16)
    mm = np.rint(read_image(path) * 65535)
    np.testing.assert_array_equal(mm, [[400, 1500, 65535], [0, 65535, 0]])
