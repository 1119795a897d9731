import subprocess
import sys

import dualdeblur


def test_every_public_name_resolves():
    assert set(dualdeblur.__all__) == {*dualdeblur._EXPORTS, "__version__"}
    for name in dualdeblur.__all__:
        assert getattr(dualdeblur, name) is not None
    assert set(dualdeblur.__all__) <= set(dir(dualdeblur))


def test_importing_the_package_loads_no_heavy_module():
    # the command installs its Ctrl-C handler before numpy, OpenCV and SciPy load
    code = "import sys, dualdeblur; print(sorted({'numpy', 'cv2', 'scipy'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_an_unknown_name_is_an_attribute_error():
    import pytest

    with pytest.raises(AttributeError, match="module 'dualdeblur' has no attribute 'nope'"):
        dualdeblur.nope  # noqa: B018
