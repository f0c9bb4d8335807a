"""Shape helpers shared by the parameterisation modules (batch-first arrays)."""

from __future__ import annotations

import functools
import math

import numpy as np


def as_vectors(x, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a float64 array whose last axis has length ``n``."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}); got {a.shape}")
    return a


def as_matrices(x, name: str = "dcm") -> np.ndarray:
    """Return ``x`` as a float64 array of shape ``(..., 3, 3)``."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim < 2 or a.shape[-2:] != (3, 3):
        raise ValueError(f"{name} must have shape (..., 3, 3); got {a.shape}")
    return a


# Large batches are converted in blocks of this many items so that the
# temporaries of each elementwise step stay in cache: on 1e6 rotations this
# is several times faster than whole-array numpy expressions.
CHUNK = 4096


def chunked(item_ndim: int):
    """Decorator: apply a batch-first function block by block over its first argument.

    ``item_ndim`` is the number of trailing axes of one item of the first
    argument (1 for vectors, 2 for matrices). Other arguments are passed
    unchanged to every block. The function may return an array or a tuple of
    arrays, each with the batch axes first.
    """

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(x, *args, **kwargs):
            a = np.asarray(x, dtype=np.float64)
            nb = a.ndim - item_ndim
            if nb < 1:
                return fn(a, *args, **kwargs)
            batch = a.shape[:nb]
            n = math.prod(batch)
            if n <= CHUNK:
                return fn(a, *args, **kwargs)
            flat = a.reshape((n,) + a.shape[nb:])
            first = fn(flat[:CHUNK], *args, **kwargs)
            single = not isinstance(first, tuple)
            firsts = (first,) if single else first
            outs = [np.empty((n,) + f.shape[1:], dtype=f.dtype) for f in firsts]
            for o, f in zip(outs, firsts, strict=True):
                o[:CHUNK] = f
            for s in range(CHUNK, n, CHUNK):
                r = fn(flat[s : s + CHUNK], *args, **kwargs)
                for o, f in zip(outs, (r,) if single else r, strict=True):
                    o[s : s + CHUNK] = f
            shaped = [o.reshape(batch + o.shape[1:]) for o in outs]
            return shaped[0] if single else tuple(shaped)

        return wrapper

    return deco
