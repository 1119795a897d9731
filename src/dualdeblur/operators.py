"""The one interface every blur operator offers, and its dot test.

The solver steps (:mod:`dualdeblur.solve`) see a blur only through
:class:`BlurOperator`: the latent-image step needs ``forward`` and
``adjoint`` (and ``normal`` for conjugate gradients), the MDF step the
columns of ``A`` (Eq. 5), the pipeline's registration ``warp`` at one pose.
:class:`dualdeblur.blur.LensBlur` is the exact operator;
:class:`dualdeblur.blur.WarpAdjoint` the same forward with a fast approximate
adjoint.

Conventions
-----------
Images are ``(H, W)`` or ``(H, W, C)`` float32; ``shape`` is ``(H, W)``. The
blur ``A`` maps a sharp image to a blurred one of the same shape, channel by
channel: ``A x = sum_p w_p W_p x`` with ``W_p`` the backward warp to pose ``p``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["BlurOperator", "dot_test"]


@runtime_checkable
class BlurOperator(Protocol):
    """What the solver steps need of a blur ``A`` (Eqs. 2-3).

    Attributes
    ----------
    shape : (H, W)
        Image shape, pixels.
    poses : (N, 3) float64 ndarray, radians
        The pose grid whose weights (the MDF) the operator applies.
    """

    shape: tuple[int, int]
    poses: np.ndarray

    def forward(self, image: np.ndarray) -> np.ndarray:
        """``A x``: the blurred image, same shape as ``image``."""
        ...

    def adjoint(self, image: np.ndarray) -> np.ndarray:
        """``A^T y`` (exact or approximate, as the operator documents)."""
        ...

    def normal(self, image: np.ndarray) -> np.ndarray:
        """``A^T A x``."""
        ...

    def columns(self, image: np.ndarray, pixels=None) -> np.ndarray:
        """The columns of ``A`` as a function of the MDF: ``W_p x`` at ``pixels``.

        ``columns(x, pixels) @ mdf == forward(x)[pixels]``: (M, N) for a grey
        image, (M, C, N) for one with C channels.
        """
        ...

    def warp(self, image: np.ndarray, i: int, interpolation: int = ...) -> np.ndarray:
        """``W_i x``: ``image`` seen at pose ``i`` (an OpenCV interpolation flag)."""
        ...


def dot_test(op, *, channels: int | None = None, dtype=np.float64, rng=0) -> float:
    """Relative error of the adjoint: ``|<A x, y> - <x, A^T y>| / |<A x, y>|``.

    Parameters
    ----------
    op : BlurOperator
    channels : int, optional
        Test on ``(H, W, channels)`` images; default ``(H, W)``.
    dtype : numpy dtype
        Of the random test images (float32 or float64).
    rng : int or numpy.random.Generator
        Seed of the test images (the same seed gives the same error).

    Returns
    -------
    float
        About the dtype's precision for an exact adjoint.

    Notes
    -----
    The inner products are taken in float64 whatever ``dtype`` is (PyLops'
    ``dottest``, seeded).
    """
    gen = np.random.default_rng(rng)
    shape = tuple(op.shape) + ((int(channels),) if channels else ())
    x = gen.standard_normal(shape).astype(dtype)
    y = gen.standard_normal(shape).astype(dtype)
    lhs = np.vdot(np.asarray(op.forward(x), np.float64), y.astype(np.float64))
    rhs = np.vdot(x.astype(np.float64), np.asarray(op.adjoint(y), np.float64))
    return float(abs(lhs - rhs) / max(abs(lhs), np.finfo(np.float64).tiny))
