"""Structured test images and small device helpers shared by the kernel tests."""

from __future__ import annotations

import errno

import numpy as np

from pixmig_cl import stages

# Shapes (rows, cols) used across the suite: tiny, non-square, moderate.
SHAPES = [(2, 2), (2, 7), (7, 2), (3, 5), (9, 6), (13, 17)]


def _colourise(grey: np.ndarray, channels: int) -> np.ndarray:
    """Give each channel a different affine version of `grey` (one flipped)."""
    if channels == 1:
        return grey[:, :, None].astype(np.float32)
    planes = []
    for c in range(channels):
        if c % 3 == 1:
            planes.append(1.0 - grey)                 # opposite-sign edge
        elif c % 3 == 2:
            planes.append(0.25 + 0.5 * grey)          # weaker edge
        else:
            planes.append(grey)
    return np.stack(planes, axis=2).astype(np.float32)


def structured(rows: int, cols: int, channels: int) -> dict[str, np.ndarray]:
    """Steps, ramps, a disk and a checkerboard, float32 (rows, cols, channels)."""
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float64)
    grey = {
        "vstep": (c >= cols // 2).astype(np.float64),
        "hstep": (r >= rows // 2).astype(np.float64),
        "diagstep": (r + c >= (rows + cols) // 2).astype(np.float64),
        "ramp": (0.03125 * c + 0.0625 * r),
        "disk": ((r - rows / 2 + 0.3) ** 2 + (c - cols / 2 + 0.2) ** 2
                 <= (min(rows, cols) / 3) ** 2).astype(np.float64),
        "checker": ((r.astype(int) // 2 + c.astype(int) // 2) % 2).astype(np.float64),
        "flat": np.full((rows, cols), 0.375),
    }
    return {name: _colourise(img, channels) for name, img in grey.items()}


def random_image(rng, rows: int, cols: int, channels: int) -> np.ndarray:
    return rng.random((rows, cols, channels), dtype=np.float32)


def build_with_option(monkeypatch, rt, filename: str, option: str):
    """From now on, build kernels/`filename` with `option` added (another program)."""
    build = type(rt).kernel

    def with_option(self, name_of_file, name, options=()):
        if name_of_file == filename:
            options = tuple(options) + (option,)
        return build(self, name_of_file, name, options)

    monkeypatch.setattr(type(rt), "kernel", with_option)


def upload(rt, array):
    array = np.ascontiguousarray(array)
    if array.size == 0:            # e.g. the vertical springs of a 1-row lattice
        return stages.empty(rt, 4)
    return stages.to_device(rt, array)


def device_springs(rt, colour: np.ndarray, table: dict):
    """Run sobel -> spring_strength -> assign_springs; return buffers and host arrays."""
    rows, cols, channels = colour.shape
    gradient = stages.sobel_gradient(rt, upload(rt, colour), rows, cols, channels)
    springs = stages.spring_strength(rt, gradient, rows, cols)
    stages.assign_springs(rt, springs, rows, cols, table)
    host = dict(
        params_h=stages.from_device(rt, springs.params_h, (rows, cols - 1, 4), np.float32),
        params_v=stages.from_device(rt, springs.params_v, (rows - 1, cols, 4), np.float32),
        tangent_h=stages.from_device(rt, springs.tangent_h, (rows, cols - 1, 2), np.float32),
        tangent_v=stages.from_device(rt, springs.tangent_v, (rows - 1, cols, 2), np.float32),
    )
    return springs, host


def straight_range(image):
    """Per channel [min(0, lowest), max(1, highest)]: shape (2, channels)."""
    flat = np.asarray(image, np.float64).reshape(-1, image.shape[-1])
    return np.stack([np.minimum(flat.min(0), 0), np.maximum(flat.max(0), 1)])


def alpha_epsilon(dtype) -> float:
    """The alpha at or below which colour stores as 0: where the output's alpha is 0."""
    return {np.dtype(np.uint8): 0.5 / 255, np.dtype(np.uint16): 0.5 / 65535}.get(
        np.dtype(dtype), 0.2 / 65535)


def unpremultiply_reference(result, bounds, dtype=np.float32):
    """Colour over alpha (0 where alpha <= `alpha_epsilon(dtype)`), clamped to `bounds`;
    alpha clamped to its own bounds."""
    result = np.array(result, np.float64)
    alpha = result[..., -1:]
    visible = alpha > alpha_epsilon(dtype)
    straight = np.where(visible, result[..., :-1] / np.where(visible, alpha, 1), 0)
    result[..., :-1] = np.clip(straight, bounds[0, :-1], bounds[1, :-1])
    result[..., -1] = np.clip(alpha[..., 0], bounds[0, -1], bounds[1, -1])
    return result


def premultiplied_reference(reference, image, *args, **kwargs):
    """`reference(image, ...)` the way the package treats alpha (last of 2 or 4
    channels): on colour times alpha, the result divided by its alpha and
    clamped to the input's range.  float64, written plainly."""
    image = np.asarray(image, np.float64)
    if image.ndim != 3 or image.shape[2] not in (2, 4):
        return reference(image, *args, **kwargs)
    alpha = np.maximum(image[..., -1:], 0)  # negative alpha counts as 0
    premultiplied = np.concatenate([image[..., :-1] * alpha, alpha], -1)
    return unpremultiply_reference(reference(premultiplied, *args, **kwargs),
                                   straight_range(image))


class FullDisk:
    """A file that takes `room` bytes through ``write``, then fails as a full disk does.

    Everything else (fileno, seek, ...) is the real file's: a writer that goes
    round ``write`` (``ndarray.tofile`` writes to the descriptor) is not
    stopped, as the old TIFF writer was not, and its file came out truncated.
    """

    def __init__(self, handle, room):
        self.handle, self.room = handle, room

    def write(self, data):
        data = bytes(data)
        if len(data) > self.room:
            self.handle.write(data[:self.room])
            self.room = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self.handle.write(data)

    def __getattr__(self, name):
        return getattr(self.handle, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.handle.close()
