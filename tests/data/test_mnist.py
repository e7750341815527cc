"""Tests for ferl.data.mnist: IDX/npz parsing, validation, the shipped pool, binarisation."""

from __future__ import annotations

import gzip
import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest

from ferl.data.mnist import (
    MNIST_FIRST_1000_COUNTS,
    DigitPool,
    MnistError,
    binarize,
    load_digit_pool,
)

N = 1200
IMAGES = "train-images-idx3-ubyte"
LABELS = "train-labels-idx1-ubyte"


@pytest.fixture(autouse=True)
def _no_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FERL_MNIST", raising=False)


def synthetic(n: int = N) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, size=(n, 28, 28), dtype=np.uint8)
    labels = (np.arange(n) % 10).astype(np.uint8)
    return images, labels


def idx_bytes(array: np.ndarray, magic: int) -> bytes:
    header = np.array([magic, *array.shape], dtype=">i4").tobytes()
    return header + array.astype(np.uint8).tobytes()


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(gzip.compress(data) if path.suffix == ".gz" else data)
    return path


def write_idx(
    directory: Path, n: int = N, gz: bool = False, n_labels: int | None = None
) -> tuple[Path, Path]:
    images, labels = synthetic(n)
    if n_labels is not None:
        labels = synthetic(n_labels)[1]
    ext = ".gz" if gz else ""
    return (
        write(directory / f"{IMAGES}{ext}", idx_bytes(images, 2051)),
        write(directory / f"{LABELS}{ext}", idx_bytes(labels, 2049)),
    )


def assert_first_1000(pool: DigitPool) -> None:
    images, labels = synthetic()
    assert pool.images.dtype == np.uint8 and pool.images.shape == (1000, 28, 28)
    assert pool.labels.dtype == np.int64 and pool.labels.shape == (1000,)
    np.testing.assert_array_equal(pool.images, images[:1000])
    np.testing.assert_array_equal(pool.labels, labels[:1000])
    np.testing.assert_array_equal(pool.for_digit(3), images[:1000][labels[:1000] == 3])


@pytest.mark.parametrize("gz", [False, True])
def test_idx_directory_and_file(tmp_path: Path, gz: bool) -> None:
    images_file, _ = write_idx(tmp_path, gz=gz)
    for path in (tmp_path, images_file, str(images_file)):
        pool = load_digit_pool(path)
        assert_first_1000(pool)
        assert str(images_file) in pool.source


def test_mixed_compression_labels_found_beside(tmp_path: Path) -> None:
    images, labels = synthetic()
    images_file = write(tmp_path / IMAGES, idx_bytes(images, 2051))
    write(tmp_path / f"{LABELS}.gz", idx_bytes(labels, 2049))
    assert_first_1000(load_digit_pool(images_file))


def test_npz(tmp_path: Path) -> None:
    images, labels = synthetic()
    np.savez(tmp_path / "mnist.npz", x_train=images, y_train=labels, x_test=images[:5])
    pool = load_digit_pool(tmp_path / "mnist.npz")
    assert_first_1000(pool)
    assert "mnist.npz" in pool.source


def test_env_var(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_idx(tmp_path, gz=True)
    monkeypatch.setenv("FERL_MNIST", str(tmp_path))
    assert_first_1000(load_digit_pool())
    monkeypatch.setenv("FERL_MNIST", str(tmp_path / "missing"))
    with pytest.raises(MnistError, match="missing"):
        load_digit_pool()


def test_pool_is_read_only(tmp_path: Path) -> None:
    write_idx(tmp_path)
    pool = load_digit_pool(tmp_path)
    with pytest.raises(ValueError):
        pool.images[0, 0, 0] = 1
    with pytest.raises(ValueError):
        pool.for_digit(10)


def _corrupt(tmp_path: Path, case: str) -> Path:
    """Write a broken MNIST source for `case`; return the path to load."""
    images, labels = synthetic()
    imgs, labs = tmp_path / IMAGES, tmp_path / LABELS
    if case == "missing_dir":
        return tmp_path / "no_such_dir"
    if case == "missing_labels":
        return write(imgs, idx_bytes(images, 2051))
    write(imgs, idx_bytes(images, 2051))
    write(labs, idx_bytes(labels, 2049))
    if case == "images_magic":
        write(imgs, idx_bytes(images, 2049))
    elif case == "labels_magic":
        write(labs, idx_bytes(labels, 2051))
    elif case == "images_truncated":
        write(imgs, idx_bytes(images, 2051)[:-1])
    elif case == "labels_truncated":
        write(labs, idx_bytes(labels, 2049)[:-1])
    elif case == "header_truncated":
        write(imgs, idx_bytes(images, 2051)[:10])
    elif case == "bad_gzip":
        imgs.unlink()
        (tmp_path / f"{IMAGES}.gz").write_bytes(b"this is not gzip data")
    elif case == "cut_gzip":
        imgs.unlink()
        data = gzip.compress(idx_bytes(images, 2051))
        (tmp_path / f"{IMAGES}.gz").write_bytes(data[: len(data) // 2])
    elif case == "count_mismatch":
        write(labs, idx_bytes(labels[:-1], 2049))
    elif case == "too_few":
        write(imgs, idx_bytes(images[:999], 2051))
        write(labs, idx_bytes(labels[:999], 2049))
    elif case == "bad_label":
        labels[1100] = 10
        write(labs, idx_bytes(labels, 2049))
    return tmp_path


CULPRIT = {
    "missing_dir": "no_such_dir",
    "missing_labels": LABELS,
    "images_magic": IMAGES,
    "labels_magic": LABELS,
    "images_truncated": IMAGES,
    "labels_truncated": LABELS,
    "header_truncated": IMAGES,
    "bad_gzip": f"{IMAGES}.gz",
    "cut_gzip": f"{IMAGES}.gz",
    "count_mismatch": LABELS,
    "too_few": IMAGES,
    "bad_label": LABELS,
}


@pytest.mark.parametrize("case", sorted(CULPRIT))
def test_corrupt_idx(tmp_path: Path, case: str) -> None:
    path = _corrupt(tmp_path, case)
    with pytest.raises(MnistError) as info:
        load_digit_pool(path)
    assert CULPRIT[case] in str(info.value)


@pytest.mark.parametrize(
    "arrays",
    [
        {"x_train": synthetic()[0]},
        {"y_train": synthetic()[1]},
        {"x_train": synthetic()[0].reshape(N, 784), "y_train": synthetic()[1]},
        {"x_train": synthetic()[0], "y_train": synthetic()[1].reshape(N, 1)},
        {"x_train": synthetic()[0], "y_train": synthetic()[1][:-1]},
        {"x_train": synthetic()[0] + 0.5, "y_train": synthetic()[1]},
    ],
    ids=["no_y", "no_x", "x_shape", "y_shape", "count", "x_values"],
)
def test_corrupt_npz(tmp_path: Path, arrays: dict[str, np.ndarray]) -> None:
    file = tmp_path / "broken.npz"
    np.savez(file, **arrays)
    with pytest.raises(MnistError, match="broken.npz"):
        load_digit_pool(file)


def test_not_an_npz(tmp_path: Path) -> None:
    file = tmp_path / "garbage.npz"
    file.write_bytes(b"garbage")
    with pytest.raises(MnistError, match="garbage.npz"):
        load_digit_pool(file)


def test_binarize_threshold() -> None:
    images = np.array([[0, 127, 128, 255]], dtype=np.uint8)
    out = binarize(images)
    assert out.dtype == np.uint8 and out.shape == images.shape
    np.testing.assert_array_equal(out, [[0, 0, 1, 1]])
    np.testing.assert_array_equal(binarize(np.array([127.0, 128.0])), [0, 1])


def test_shipped_pool_is_the_papers_first_1000_images() -> None:
    pool = load_digit_pool()
    assert load_digit_pool() is pool  # cached in-process
    assert pool.source == "first 1000 MNIST training images, shipped with ferl"
    assert pool.images.dtype == np.uint8 and pool.images.shape == (1000, 28, 28)
    assert pool.labels.dtype == np.int64 and pool.labels.shape == (1000,)
    digest = hashlib.sha256(pool.images.tobytes()).hexdigest()
    assert digest == "2304e0137aea1f236247daacc2dcaf275996895e40c4bb0760c448434d361d1a"
    assert pool.labels[:10].tolist() == [5, 0, 4, 1, 9, 2, 1, 3, 1, 4]
    assert np.bincount(pool.labels).tolist() == [97, 116, 99, 93, 105, 92, 94, 117, 87, 100]
    assert [MNIST_FIRST_1000_COUNTS[d] for d in range(10)] == np.bincount(pool.labels).tolist()


def test_shipped_files_and_their_license_are_package_data() -> None:
    from ferl.data import mnist

    names = {p.name for p in mnist.SHIPPED_DIR.iterdir()}
    assert {"train-images-idx3-ubyte-first1000.gz", "train-labels-idx1-ubyte-first1000.gz"} <= names
    license_text = (mnist.SHIPPED_DIR / "LICENSE-MNIST").read_text()
    assert "Attribution-Share Alike 3.0" in license_text and "LeCun" in license_text
    # The same files load through the ordinary path too (the directory lookup with their names).
    images = mnist._read_idx(mnist.SHIPPED_DIR / "train-images-idx3-ubyte-first1000.gz", 2051)
    np.testing.assert_array_equal(images, load_digit_pool().images)


def _shipped_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the shipped folder that ``shipped_pool`` reads instead (cache cleared)."""
    from ferl.data import mnist

    copy = tmp_path / "mnist_first1000"
    shutil.copytree(mnist.SHIPPED_DIR, copy)
    monkeypatch.setattr(mnist, "SHIPPED_DIR", copy)
    mnist.shipped_pool.cache_clear()
    monkeypatch.delenv("FERL_MNIST", raising=False)
    return copy


@pytest.mark.parametrize("damage", ["missing", "truncated", "flipped_pixel", "wrong_labels"])
def test_damaged_package_data_is_a_clear_error(tmp_path, monkeypatch, damage) -> None:
    from ferl.data import mnist

    copy = _shipped_copy(tmp_path, monkeypatch)
    images_file = copy / "train-images-idx3-ubyte-first1000.gz"
    labels_file = copy / "train-labels-idx1-ubyte-first1000.gz"
    if damage == "missing":
        images_file.unlink()
        expected = "not found"
    elif damage == "truncated":
        images_file.write_bytes(images_file.read_bytes()[:1000])
        expected = "cannot read"
    elif damage == "flipped_pixel":
        raw = bytearray(gzip.decompress(images_file.read_bytes()))
        raw[16 + 400] ^= 0xFF
        images_file.write_bytes(gzip.compress(bytes(raw)))
        expected = "SHA-256"
    else:
        raw = bytearray(gzip.decompress(labels_file.read_bytes()))
        raw[8] = (raw[8] + 1) % 10
        labels_file.write_bytes(gzip.compress(bytes(raw)))
        expected = "label counts"
    try:
        with pytest.raises(MnistError, match=expected) as err:
            load_digit_pool()
        assert "reinstall ferl" in str(err.value)
    finally:
        mnist.shipped_pool.cache_clear()


def test_no_mlxtend_needed(monkeypatch) -> None:
    """The default pool never imports mlxtend (no longer a dependency)."""
    import builtins

    from ferl.data import mnist

    real_import = builtins.__import__

    def guarded(name, *args, **kwargs):
        if name.startswith("mlxtend"):
            raise ImportError("mlxtend must not be needed")
        return real_import(name, *args, **kwargs)

    mnist.shipped_pool.cache_clear()
    monkeypatch.delenv("FERL_MNIST", raising=False)
    monkeypatch.setattr(builtins, "__import__", guarded)
    assert load_digit_pool().source.endswith("shipped with ferl")
