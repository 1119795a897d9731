"""Image and depth files, and output folders written whole or not at all.

The one place where the package touches image files: every reader returns the
package's array conventions and every writer is atomic (a temporary file or
folder beside the target, renamed into place when complete). An output is
*claimed* while it is written (:func:`claim_output`): of two runs writing to
the same output at once, one wins and the other is told the output is taken.

Conventions
-----------
Images are float32 in [0, 1], ``(H, W)`` grey or ``(H, W, 3)`` **RGB** (files
on disk are read and written through OpenCV, which is BGR; the conversion
happens here and nowhere else). Depth is float32 **metres** along the optical
axis (z), ``(H, W)``, NaN where unknown. Disparity is in pixels, positive, left
image minus right image column (Middlebury convention). Files and folders are
created with the usual permissions (``0o666`` / ``0o777`` less the umask).
"""

from __future__ import annotations

import errno
import math
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX: claims are lock files made with O_EXCL
    fcntl = None

__all__ = [
    "atomic_file",
    "check_positive_number",
    "claim_output",
    "commit_output",
    "image_bit_depth",
    "output_folder",
    "prepare_output",
    "read_depth",
    "read_disparity_png",
    "read_image",
    "write_image",
]

_IMAGE_SUFFIXES = (".png", ".tif", ".tiff")


def _umask_mode(mode: int) -> int:
    """``mode`` less the process's umask (what ``open`` / ``mkdir`` would give)."""
    umask = os.umask(0)
    os.umask(umask)
    return mode & ~umask


def check_positive_number(value, name: str, *, allow_zero: bool = False) -> float:
    """``value`` as a float that is finite and > 0 (>= 0 with ``allow_zero``).

    Parameters
    ----------
    value : float or anything ``float()`` takes
    name : str
        Named in the error message.
    allow_zero : bool
        Accept 0.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Not a number, not finite, or below the bound (the message names ``name`` and the
        bound).
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v}")
    return v


@contextmanager
def atomic_file(path: str | os.PathLike, *, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary file beside ``path`` to write; on success it becomes ``path``.

    Parameters
    ----------
    path : str or path-like
        The file to write; its folder must exist. An existing file of that name is
        replaced, whole, once the ``with`` block ends without an error.
    suffix : str
        Ending of the temporary file's name (writers that pick the format by the
        ending, such as matplotlib's ``savefig``, want the target's).

    Yields
    ------
    pathlib.Path
        The temporary file (``.<name>.XXXXXXXX<suffix>``, empty) in the folder of ``path``.
        Once written it gets mode ``0o666`` less the umask and is renamed to ``path``; on an
        error it is removed and ``path`` is left as it was.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _umask_mode(0o666))  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------
# Image and depth files
# --------------------------------------------------------------------------


def _check_readable(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"No such file: {str(p)!r}; check the path")
    if not p.is_file():
        raise ValueError(f"Not a regular file: {str(p)!r}; give the path of an image file")
    return p


def _imread(path: str | os.PathLike) -> tuple[Path, np.ndarray]:
    p = _check_readable(path)
    # imdecode of the bytes instead of imread: works for any path encoding.
    buf = np.fromfile(str(p), dtype=np.uint8)
    arr = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if arr is None:
        raise ValueError(
            f"Cannot read {str(p)!r} as an image (not a PNG/TIFF/JPEG OpenCV can "
            "decode, or the file is damaged)"
        )
    return p, arr


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as float32 in [0, 1].

    Parameters
    ----------
    path : str or path-like
        8- or 16-bit PNG / TIFF / JPEG (float32 TIFF is taken as already in
        [0, 1]).

    Returns
    -------
    image : (H, W, 3) RGB or (H, W) grey float32 ndarray
        Integer files are divided by their type's maximum (255 or 65535); an
        alpha channel is dropped.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file cannot be decoded or has an unsupported layout.
    """
    p, arr = _imread(path)
    if arr.ndim == 3:
        c = arr.shape[2]
        if c == 1:
            arr = arr[:, :, 0]
        elif c == 2:  # grey + alpha
            arr = arr[:, :, 0]
        elif c == 3:
            arr = cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
        elif c == 4:
            arr = cv2.cvtColor(arr, cv2.COLOR_BGRA2RGB)
        else:
            raise ValueError(
                f"{str(p)!r}: expected 1, 3 or 4 channels, got {c}; save it as grey or RGB"
            )
    elif arr.ndim != 2:
        raise ValueError(f"{str(p)!r}: expected a 2-D image, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return (arr.astype(np.float32) / 255.0).astype(np.float32)
    if arr.dtype == np.uint16:
        return (arr.astype(np.float32) / 65535.0).astype(np.float32)
    if np.issubdtype(arr.dtype, np.floating):
        out = arr.astype(np.float32)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{str(p)!r}: float image has NaN/inf pixels")
        return out
    raise ValueError(
        f"{str(p)!r}: expected 8-bit, 16-bit or float pixels, got {arr.dtype}; "
        "re-save it as 8- or 16-bit PNG"
    )


def image_bit_depth(path: str | os.PathLike) -> int:
    """The bit depth to write a result of the image file ``path`` in: 16 or 8.

    Returns
    -------
    int
        16 for a file of 16-bit pixels, else 8 (8-bit and float files).

    Raises
    ------
    FileNotFoundError, ValueError
        As :func:`read_image`.
    """
    return 16 if _imread(path)[1].dtype == np.uint16 else 8


def read_depth(path: str | os.PathLike) -> np.ndarray:
    """Read a depth map in metres.

    Parameters
    ----------
    path : str or path-like
        ``.npy`` holding a float (H, W) array in metres; a 16-bit PNG / TIFF in
        **millimetres**; or a float TIFF in metres.

    Returns
    -------
    depth : (H, W) float32 ndarray, metres
        NaN where unknown: NaN/inf in the file, and 0 (the "unknown" code of
        integer depth files) in every format.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is unreadable, not 2-D, 8-bit, or has negative depth.
    """
    p = _check_readable(path)
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise ValueError(f"Cannot read {str(p)!r} as a .npy array: {err}") from None
        if not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(
                f"{str(p)!r}: .npy depth must be float metres, got dtype {arr.dtype}; "
                "save depth.astype(np.float32)"
            )
        depth = arr.astype(np.float64)
    else:
        _, arr = _imread(p)
        if arr.ndim != 2:
            raise ValueError(
                f"{str(p)!r}: depth must be a single-channel (H, W) image, got shape {arr.shape}"
            )
        if arr.dtype == np.uint16:
            depth = arr.astype(np.float64) / 1000.0
        elif np.issubdtype(arr.dtype, np.floating):
            depth = arr.astype(np.float64)
        else:
            raise ValueError(
                f"{str(p)!r}: depth images must be 16-bit millimetres or float metres, "
                f"got {arr.dtype}; 8 bits cannot hold depth"
            )
    if depth.ndim != 2:
        raise ValueError(f"{str(p)!r}: depth must be 2-D (H, W), got shape {depth.shape}")
    with np.errstate(invalid="ignore"):
        if np.any(depth < 0):
            raise ValueError(
                f"{str(p)!r}: depth must be >= 0 metres (0 or NaN = unknown), got min "
                f"{np.nanmin(depth):g}"
            )
    depth[~np.isfinite(depth) | (depth == 0)] = np.nan
    return depth.astype(np.float32)


def read_disparity_png(path: str | os.PathLike, *, scale: float = 1.0) -> np.ndarray:
    """Read an integer disparity map (PNG), 0 meaning unknown.

    Parameters
    ----------
    path : str or path-like
        8- or 16-bit single-channel PNG.
    scale : float, optional
        Pixels of disparity per stored unit: ``disparity = value * scale``
        (1.0 by default; ``1 / 256`` for KITTI-style files).

    Returns
    -------
    disparity : (H, W) float32 ndarray, pixels
        NaN where the stored value is 0.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If `scale` is not a finite number > 0, or the file cannot be decoded,
        has more than one channel or is not 8- or 16-bit.
    """
    s = check_positive_number(scale, "scale")
    p, arr = _imread(path)
    if arr.ndim != 2:
        raise ValueError(
            f"{str(p)!r}: disparity must be a single-channel PNG, got shape {arr.shape}"
        )
    if arr.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"{str(p)!r}: disparity PNG must be 8- or 16-bit, got {arr.dtype}")
    disp = arr.astype(np.float64) * s
    disp[arr == 0] = np.nan
    return disp.astype(np.float32)


def write_image(path: str | os.PathLike, image: np.ndarray, bit_depth: int = 8) -> Path:
    """Write a float image in [0, 1] as an 8- or 16-bit PNG or TIFF.

    Parameters
    ----------
    path : str or path-like
        Ends in ``.png``, ``.tif`` or ``.tiff``; its folder must exist. The file
        is written whole (temporary file, then rename) or not at all; an
        existing file of that name is replaced. Its mode is ``0o666`` less the
        umask.
    image : (H, W) or (H, W, 3) RGB array_like
        Values are clipped to [0, 1], then scaled and rounded.
    bit_depth : {8, 16}
        Bits per channel.

    Returns
    -------
    path : pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        If the suffix or `bit_depth` is not supported, or `image` has another
        shape or NaN/inf pixels.
    FileNotFoundError
        If the folder of `path` does not exist.
    OSError
        If OpenCV cannot encode the image.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in _IMAGE_SUFFIXES:
        raise ValueError(
            f"write_image: {str(p)!r} must end in one of {_IMAGE_SUFFIXES}, got {suffix!r}"
        )
    if bit_depth not in (8, 16):
        raise ValueError(f"write_image: bit_depth must be 8 or 16, got {bit_depth!r}")
    if not p.parent.is_dir():
        raise FileNotFoundError(
            f"write_image: folder {str(p.parent)!r} does not exist; create it first"
        )
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ValueError(
            f"write_image: image must be (H, W) or (H, W, 3) RGB, got shape {img.shape}"
        )
    img = img.astype(np.float64)
    if not np.all(np.isfinite(img)):
        raise ValueError("write_image: image has NaN/inf pixels; replace them before writing")
    maxval = 255 if bit_depth == 8 else 65535
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    out = np.rint(np.clip(img, 0.0, 1.0) * maxval).astype(dtype)
    if out.ndim == 3:
        out = cv2.cvtColor(out, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(suffix, out)
    if not ok:
        raise OSError(f"write_image: OpenCV could not encode {str(p)!r}")
    with atomic_file(p) as tmp:
        tmp.write_bytes(buf.tobytes())
    return p


# --------------------------------------------------------------------------
# Output folders
# --------------------------------------------------------------------------


#: Claims this process holds: lock file -> [thread id, file descriptor, depth].
_claims: dict[str, list] = {}
_claims_guard = threading.Lock()


def _lock_file(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(path, lock file)``: the claim on ``path`` is ``.<name>.lock`` beside it."""
    p = Path(os.path.abspath(path))
    parent = p.parent.resolve()  # one lock for every spelling of the folder
    return p, parent / f".{p.name}.lock"


def _taken(path: Path, lock: Path, owner: str) -> FileExistsError:
    who = f" (process {owner})" if owner else ""
    return FileExistsError(
        f"{path} is taken: another dualdeblur run{who} is writing it; wait for it to "
        f"finish, or choose another output"
        + ("" if fcntl else f" (if none is running, remove {lock})")
    )


def _owner(fd: int, tries: int = 20, wait_s: float = 0.005) -> str:
    """The process id written in a held lock file ("" if none comes within ~0.1 s).

    The holder writes its id just after it locks, so a reader that comes in
    between waits a moment for it.
    """
    for _ in range(tries):
        owner = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if owner:
            return owner
        time.sleep(wait_s)
    return ""


def _acquire(path: Path, lock: Path) -> int:
    """Lock ``lock`` for this process (its descriptor), or raise :func:`_taken`'s error."""
    if not lock.parent.is_dir():
        raise FileNotFoundError(f"{lock.parent}: the folder for the output does not exist")
    if fcntl is None:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            raise _taken(path, lock, "") from None
    else:
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                owner = _owner(fd)
                os.close(fd)
                raise _taken(path, lock, owner) from None
            # the holder before us unlinks the file as it lets go: lock the file that is there
            try:
                if os.path.samestat(os.fstat(fd), os.stat(lock)):
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


@contextmanager
def claim_output(path: str | os.PathLike) -> Iterator[Path]:
    """Hold the output ``path`` (a folder or file to create) while the block runs.

    A claim is a lock file ``.<name>.lock`` beside ``path``, locked (``flock``)
    by this process and removed when the block ends; the kernel lets go of the
    lock when a process dies, so a killed run leaves no stale claim. A claim
    taken again by the same thread is the same claim (nested blocks are fine).

    Parameters
    ----------
    path : str or path-like
        The output; its parent folder must exist.

    Yields
    ------
    pathlib.Path
        The absolute ``path``.

    Raises
    ------
    FileExistsError
        Another process (or another thread of this one) holds the claim: the
        message says the output is taken.
    FileNotFoundError
        The parent folder of ``path`` does not exist.
    """
    p, lock = _lock_file(path)
    key, me = str(lock), threading.get_ident()
    with _claims_guard:
        held = _claims.get(key)
        if held is not None and held[0] != me:
            raise _taken(p, lock, str(os.getpid()))
        if held is None:
            held = _claims[key] = [me, _acquire(p, lock), 0]
        held[2] += 1
    try:
        yield p
    finally:
        with _claims_guard:
            held[2] -= 1
            if held[2] == 0:
                del _claims[key]
                Path(lock).unlink(missing_ok=True)  # before letting go (see _acquire)
                os.close(held[1])


def prepare_output(path: str | os.PathLike) -> Path:
    """A hidden temporary folder beside ``path`` to write into.

    Parameters
    ----------
    path : str or path-like
        The folder the output will have once :func:`commit_output` moves it
        into place. It must not exist, or be an empty folder; its parent
        folder must exist.

    Returns
    -------
    tmp : pathlib.Path
        A new empty folder ``.<name>.XXXXXXXX`` in the parent of `path`, mode
        ``0o777`` less the umask.

    Raises
    ------
    FileExistsError
        If `path` exists and is not an empty folder: nothing the user has is
        ever overwritten; or another run claims it (:func:`claim_output`).
    FileNotFoundError
        If the parent folder of `path` does not exist.
    """
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(f"{path} already exists and is not empty; choose another -o DIR")
    parent = path.resolve().parent
    if not parent.is_dir():
        raise FileNotFoundError(f"{parent}: the folder for the output does not exist")
    with claim_output(path):  # refused while another run writes it
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=parent))
    tmp.chmod(_umask_mode(0o777))
    return tmp


def commit_output(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move a finished temporary folder into place (results appear whole or not at all).

    Parameters
    ----------
    tmp : str or path-like
        The folder :func:`prepare_output` gave, with everything written.
    path : str or path-like
        Its final name: absent, or an empty folder (replaced).

    Notes
    -----
    Every file under `tmp` gets mode ``0o666`` and every folder ``0o777``,
    less the umask, before the rename.
    """
    tmp, path = Path(tmp), Path(path)
    for f in tmp.rglob("*"):
        f.chmod(_umask_mode(0o777 if f.is_dir() else 0o666))
    try:
        if path.exists():
            path.rmdir()  # empty (checked before)
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR):
            raise
        raise FileExistsError(
            f"{path} appeared while this run was writing it (written by another program); "
            "nothing of this run was put there"
        ) from None


@contextmanager
def output_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` to write into; on success it becomes ``path``.

    :func:`prepare_output` then, once the ``with`` block ends without an error,
    :func:`commit_output`, all the while holding the claim on ``path``
    (:func:`claim_output`: another run writing it at once is refused); on an error
    (or Ctrl-C) the temporary folder is removed and nothing appears at ``path``.

    Parameters
    ----------
    path : str or path-like
        The folder to create: it must not exist, or be an empty folder (checked before the
        block runs); its parent folder must exist.

    Yields
    ------
    pathlib.Path
        The temporary folder.

    Raises
    ------
    FileExistsError, FileNotFoundError
        As :func:`prepare_output`.
    """
    with claim_output(path):
        tmp = prepare_output(path)
        try:
            yield tmp
            commit_output(tmp, path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
