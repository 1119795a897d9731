import numpy as np
import pytest

from dualdeblur.camera import Lens, Rig


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def small_rig():
    """A narrow-wide rig with asymmetric 64x48 images (so a swapped axis shows)."""
    narrow = Lens(64, 48, 80.0, name="narrow", exposure=(0.0, 0.05))
    wide = Lens(64, 48, 40.0, name="wide", exposure=(0.0, 0.05))
    return Rig(narrow, wide, baseline=np.array([0.01, 0.0, 0.0]), cor=np.array([0.03, 0.08, -0.1]))
