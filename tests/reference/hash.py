"""Float-free reference of kernels/hash.h (Wellons' lowbias32), on uint32 arrays."""

import numpy as np

_M32 = 0xFFFFFFFF


def _u32(a) -> np.ndarray:
    return (np.asarray(a, np.int64) & _M32).astype(np.uint32)


def mix(h) -> np.ndarray:
    h = np.array(_u32(h), ndmin=1)
    h ^= h >> np.uint32(16)
    h *= np.uint32(0x7FEB352D)
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x846CA68B)
    h ^= h >> np.uint32(16)
    return h
