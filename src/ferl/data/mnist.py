"""MNIST digit images for the digit floor gridworld (Elfwing, Uchibe & Doya 2013, section 2.4).

The paper's states are binarised MNIST digits: "For each state, we used 20 different digit images
that were randomly selected from the first 1000 images in the MNIST data set."  This module
provides that pool of candidate images; the gridworld draws its 20 images per digit from it.

Sources, tried in this order by :func:`load_digit_pool`:

1. **Files you name** (the ``path`` argument, else the ``FERL_MNIST`` environment variable): a
   directory holding ``train-images-idx3-ubyte`` and ``train-labels-idx1-ubyte`` (each optionally
   ``.gz``), the images IDX file itself (labels file found beside it), or a Keras-style ``mnist.npz``
   with ``x_train`` / ``y_train``.  The pool is the first 1000 training images in file order.
2. **The shipped pool** (neither given): ferl ships the first 1000 MNIST training images and their
   labels as package data (``ferl/data/mnist_first1000/``, IDX format, gzip; CC BY-SA 3.0, see the
   ``LICENSE-MNIST`` file there).  It is exactly the paper's pool, checked against a SHA-256 of the
   image payload and the label counts on every load, so a new user gets it offline.

Nothing here ever accesses the network.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "MNIST_FIRST_1000_COUNTS",
    "DigitPool",
    "MnistError",
    "binarize",
    "load_digit_pool",
    "shipped_pool",
]

#: Label histogram of the first 1000 MNIST training images (sums to 1000); the shipped pool is checked
#: against it.
MNIST_FIRST_1000_COUNTS: dict[int, int] = {
    0: 97,
    1: 116,
    2: 99,
    3: 93,
    4: 105,
    5: 92,
    6: 94,
    7: 117,
    8: 87,
    9: 100,
}

POOL_SIZE = 1000  # "the first 1000 images in the MNIST data set" (section 2.4)
SIDE = 28  # MNIST images are 28x28 pixels
IMAGES_MAGIC = 2051
LABELS_MAGIC = 2049
IMAGES_NAME = "train-images-idx3-ubyte"
LABELS_NAME = "train-labels-idx1-ubyte"
ENV_VAR = "FERL_MNIST"
SHIPPED_DIR = Path(__file__).with_name("mnist_first1000")
#: SHA-256 of the uncompressed image payload (bytes 16 onward of the IDX3 file) of the first 1000
#: MNIST training images, as given in the provenance of the shipped files.
SHIPPED_IMAGES_SHA256 = "2304e0137aea1f236247daacc2dcaf275996895e40c4bb0760c448434d361d1a"
SHIPPED_SOURCE = "first 1000 MNIST training images, shipped with ferl"


class MnistError(ValueError):
    """An MNIST file or directory is missing or malformed; the message names the file."""


@dataclass(frozen=True)
class DigitPool:
    """Candidate digit images for the digit floor states (section 2.4).

    Attributes:
        images: uint8 array of shape (n, 28, 28), grayscale 0..255 (read-only).
        labels: int64 array of shape (n,), digit of each image (read-only).
        source: human-readable description of where the images came from.
    """

    images: np.ndarray
    labels: np.ndarray
    source: str

    def for_digit(self, digit: int) -> np.ndarray:
        """All pool images of ``digit`` (uint8, shape (n_d, 28, 28)), in pool order."""
        if digit not in range(10):
            raise ValueError(f"digit must be in 0..9, got {digit!r}")
        return self.images[self.labels == digit]


def binarize(images: np.ndarray) -> np.ndarray:
    """Binarise grayscale images as in section 2.4: pixel >= 128 -> 1, else (<= 127) -> 0.

    Returns a uint8 array of the same shape.
    """
    return (np.asarray(images) >= 128).astype(np.uint8)


def load_digit_pool(path: str | os.PathLike | None = None) -> DigitPool:
    """The paper's image pool: the first 1000 MNIST training images (section 2.4).

    Resolution order: ``path`` argument, else the ``FERL_MNIST`` environment variable, else the pool
    shipped with ferl (see the module docstring).  ``path`` may be an MNIST directory, the images
    IDX file (optionally ``.gz``), or an ``.npz`` with ``x_train`` and ``y_train``.

    Raises:
        MnistError: a given file or directory is missing or malformed.
    """
    origin = ""
    if path is None and os.environ.get(ENV_VAR):
        path, origin = os.environ[ENV_VAR], f" (from ${ENV_VAR})"
    if path is None:
        return shipped_pool()
    p = Path(path)
    if not p.exists():
        raise MnistError(f"MNIST path {p}{origin} does not exist")
    if p.is_dir():
        images_file = _find_in_dir(p, IMAGES_NAME)
        labels_file = _find_in_dir(p, LABELS_NAME)
    elif p.suffix == ".npz":
        return _npz_pool(p)
    else:
        images_file, labels_file = p, _labels_beside(p)
    images = _read_idx(images_file, IMAGES_MAGIC)
    labels = _read_idx(labels_file, LABELS_MAGIC)
    source = f"MNIST IDX files {images_file} (first {POOL_SIZE} training images)"
    return _first_1000(images, labels, images_file, labels_file, source)


def _find_in_dir(directory: Path, name: str) -> Path:
    """``directory/name``, else ``directory/name.gz``."""
    for candidate in (directory / name, directory / f"{name}.gz"):
        if candidate.is_file():
            return candidate
    raise MnistError(f"MNIST directory {directory} has neither {name} nor {name}.gz")


def _labels_beside(images_file: Path) -> Path:
    """The labels IDX file next to ``images_file`` (``images``/``idx3`` -> ``labels``/``idx1``)."""
    stem = images_file.name.removesuffix(".gz")
    labels_stem = stem.replace("images", "labels").replace("idx3", "idx1")
    if labels_stem == stem:
        raise MnistError(
            f"cannot derive the labels file name from MNIST images file {images_file} "
            f"(expected a name like {IMAGES_NAME}[.gz])"
        )
    for name in (labels_stem, f"{labels_stem}.gz"):
        if (images_file.parent / name).is_file():
            return images_file.parent / name
    raise MnistError(
        f"MNIST labels file {images_file.parent / labels_stem}[.gz] not found "
        f"beside images file {images_file}"
    )


def _read_idx(file: Path, magic: int) -> np.ndarray:
    """Parse an IDX images (magic 2051) or labels (magic 2049) file, optionally gzipped."""
    try:
        if file.suffix == ".gz":
            with gzip.open(file, "rb") as f:
                data = f.read()
        else:
            data = file.read_bytes()
    except (OSError, EOFError, zlib.error) as exc:  # BadGzipFile is an OSError
        raise MnistError(f"MNIST file {file}: cannot read ({exc})") from exc
    ndim = 3 if magic == IMAGES_MAGIC else 1
    header_len = 4 * (1 + ndim)
    if len(data) < header_len:
        raise MnistError(
            f"MNIST file {file} is truncated: {len(data)} bytes, shorter than the "
            f"{header_len}-byte IDX header"
        )
    header = np.frombuffer(data, dtype=">i4", count=1 + ndim)
    if int(header[0]) != magic:
        kind = "images" if magic == IMAGES_MAGIC else "labels"
        raise MnistError(
            f"MNIST file {file} has IDX magic number {int(header[0])}, expected {magic} ({kind} file)"
        )
    shape = tuple(int(d) for d in header[1:])
    if ndim == 3 and shape[1:] != (SIDE, SIDE):
        raise MnistError(f"MNIST file {file} holds {shape[1]}x{shape[2]} images, expected 28x28")
    size = int(np.prod(shape))
    if len(data) - header_len < size:
        raise MnistError(
            f"MNIST file {file} is truncated: header promises {size} data bytes, "
            f"found {len(data) - header_len}"
        )
    return np.frombuffer(data, dtype=np.uint8, count=size, offset=header_len).reshape(shape)


def _npz_pool(file: Path) -> DigitPool:
    """Pool from a Keras-style ``mnist.npz`` (keys ``x_train``, ``y_train``)."""
    if not zipfile.is_zipfile(file):
        raise MnistError(f"MNIST file {file}: not a NumPy .npz archive (a zip file)")
    try:
        with np.load(file, allow_pickle=False) as npz:
            missing = {"x_train", "y_train"} - set(npz.files)
            if missing:
                raise MnistError(
                    f"MNIST file {file} lacks key(s) {sorted(missing)} (has {sorted(npz.files)})"
                )
            images, labels = npz["x_train"], npz["y_train"]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, MnistError):
            raise
        raise MnistError(f"MNIST file {file}: cannot read as .npz ({exc})") from exc
    if images.ndim != 3 or images.shape[1:] != (SIDE, SIDE):
        raise MnistError(f"MNIST file {file}: x_train has shape {images.shape}, expected (n, 28, 28)")
    if labels.ndim != 1:
        raise MnistError(f"MNIST file {file}: y_train has shape {labels.shape}, expected (n,)")
    if images.dtype != np.uint8:
        if not np.array_equal(images, np.clip(np.round(images), 0, 255)):
            raise MnistError(f"MNIST file {file}: x_train values are not integers in 0..255")
        images = images.astype(np.uint8)
    source = f"MNIST npz file {file} (first {POOL_SIZE} training images)"
    return _first_1000(images, labels, file, file, source)


def _first_1000(
    images: np.ndarray, labels: np.ndarray, images_file: Path, labels_file: Path, source: str
) -> DigitPool:
    """Validate images/labels and keep the first 1000, in file order."""
    if len(images) != len(labels):
        where = images_file if images_file == labels_file else f"{images_file} / {labels_file}"
        raise MnistError(f"MNIST {where}: {len(images)} images but {len(labels)} labels")
    if len(images) < POOL_SIZE:
        raise MnistError(f"MNIST file {images_file} holds {len(images)} images, need at least {POOL_SIZE}")
    if not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0 or labels.max() > 9:
        raise MnistError(f"MNIST file {labels_file} has labels that are not integers in 0..9")
    return _frozen_pool(images[:POOL_SIZE], labels[:POOL_SIZE], source)


def _frozen_pool(images: np.ndarray, labels: np.ndarray, source: str) -> DigitPool:
    """A DigitPool owning read-only copies (safe to share from a cache)."""
    images = np.array(images, dtype=np.uint8)
    labels = np.array(labels, dtype=np.int64)
    images.flags.writeable = False
    labels.flags.writeable = False
    return DigitPool(images=images, labels=labels, source=source)


@functools.lru_cache(maxsize=1)
def shipped_pool() -> DigitPool:
    """The first 1000 MNIST training images shipped with ferl (cached per process).

    The payload is checked on every first load: the SHA-256 of the uncompressed image bytes and the
    label counts of section 2.4's pool.

    Raises:
        MnistError: the package data is missing or does not match the checksums (a broken install).
    """
    images_file = SHIPPED_DIR / f"{IMAGES_NAME}-first1000.gz"
    labels_file = SHIPPED_DIR / f"{LABELS_NAME}-first1000.gz"
    hint = "ferl's package data is missing or damaged; reinstall ferl, or point FERL_MNIST at MNIST files"
    for file in (images_file, labels_file):
        if not file.is_file():
            raise MnistError(f"shipped MNIST file {file} not found: {hint}")
    try:
        images = _read_idx(images_file, IMAGES_MAGIC)
        labels = _read_idx(labels_file, LABELS_MAGIC)
    except MnistError as exc:
        raise MnistError(f"{exc}: {hint}") from exc
    digest = hashlib.sha256(images.tobytes()).hexdigest()
    if digest != SHIPPED_IMAGES_SHA256:
        raise MnistError(
            f"shipped MNIST file {images_file}: image payload has SHA-256 {digest}, "
            f"expected {SHIPPED_IMAGES_SHA256}: {hint}"
        )
    counts = np.bincount(labels, minlength=10).tolist() if len(labels) else []
    expected = [MNIST_FIRST_1000_COUNTS[d] for d in range(10)]
    if len(images) != POOL_SIZE or counts != expected:
        raise MnistError(
            f"shipped MNIST file {labels_file}: label counts {counts}, expected {expected}: {hint}"
        )
    return _frozen_pool(images, labels, SHIPPED_SOURCE)
