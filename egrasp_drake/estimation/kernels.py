"""Which path the estimator's inner loops take: numba-compiled kernels or numpy (issue 14).

The estimator's time is a long tail of small numpy calls (each costs 4-10 thousand
instructions whatever its size), so its hot loops -- the passes over the environment, the
support's height map, the sensor-noise columns, the hand placement's interval tests and order
statistics -- have compiled twins in :mod:`egrasp_drake.estimation.kernels_numba`.  The numpy
code stays where it was, as the reference: the compiled path computes the same quantities with
the same elementwise arithmetic (the sorts and selections are exact; a BLAS dot product may
round differently from a loop in the last bit, which moves a point across a threshold only at
an exact tie), and ``tests/estimation/test_kernels.py`` asserts that both give the same grasps.

The switch: the compiled path when numba is importable, unless the environment variable
``EGRASP_NO_NUMBA`` is set to anything but ``0`` (read at import); :func:`use` (a context
manager) or :func:`set_enabled` override it, e.g. for tests that run both paths.  numba is
imported, and its cached machine code loaded, on the first estimate that uses it (under a
second): importing the estimator does not pay it.  The first estimate after installing (or
after a change to ``kernels_numba.py``) compiles the kernels and caches them next to it (or in
``NUMBA_CACHE_DIR``): tens of seconds, once.  ``python -m egrasp_drake.estimation.warm_up``
does that ahead of time.

Layer 1: numpy, with numba optional.
"""

from __future__ import annotations

import importlib.util
import os
from contextlib import contextmanager

import numpy as np

__all__ = ["available", "compiled", "enabled", "masked_kth", "set_enabled", "use"]

_AVAILABLE = importlib.util.find_spec("numba") is not None
_enabled = _AVAILABLE and os.environ.get("EGRASP_NO_NUMBA", "0") in ("", "0")
_module = None


def available() -> bool:
    """Whether numba is installed (the compiled path can be used)."""
    return _AVAILABLE


def enabled() -> bool:
    """Whether the estimator takes the compiled path now."""
    return _enabled


def set_enabled(on: bool) -> None:
    """Take the compiled path (``on``) or the numpy one from now on; asking for the compiled
    path without numba installed raises ``RuntimeError``."""
    global _enabled
    if on and not _AVAILABLE:
        raise RuntimeError("the compiled path needs numba: pip install 'egrasp_drake[fast]'")
    _enabled = bool(on)


@contextmanager
def use(backend: str):
    """``with kernels.use("numpy"):`` (or ``"numba"``): that path inside the block."""
    if backend not in ("numpy", "numba"):
        raise ValueError(f"backend = {backend!r} must be 'numpy' or 'numba'")
    before = _enabled
    set_enabled(backend == "numba")
    try:
        yield
    finally:
        set_enabled(before)


def compiled():
    """The compiled kernels' module when the compiled path is on, else None (the caller then
    takes its numpy path)."""
    global _module
    if not _enabled:
        return None
    if _module is None:
        from egrasp_drake.estimation import kernels_numba

        _module = kernels_numba
    return _module


def masked_kth(mask: np.ndarray | None, values: np.ndarray, *ks: np.ndarray):
    """In each row of ``values`` (n, m) (or (m,), shared by the rows), the ``k``-th smallest
    (0-based) of the entries where ``mask`` (n, m) is True (None: all of them), for each
    ``k`` of ``ks`` ((n,) ints, 0 <= k < m): +inf where the row has no more than ``k`` of
    them.  Returns (n,) for one ``k``, a tuple of them for several (one sort of the rows on
    the numpy path).  The k-th largest is ``-masked_kth(mask, -values, k)``."""
    if mask is not None:
        values = np.broadcast_to(values, mask.shape)
    kern = compiled()
    if kern is not None:
        k = np.stack([np.asarray(kk, dtype=np.int64) for kk in ks], axis=1)
        out = kern.row_kth(values, k) if mask is None else kern.masked_kth(mask, values, k)
        return out[:, 0] if len(ks) == 1 else tuple(out.T)
    # (the rows sorted with +inf for the entries left out: the k-th of a row with no more
    # than k entries is one of those)
    ranked = np.sort(values if mask is None else np.where(mask, values, np.inf), axis=1)
    rows = np.arange(ranked.shape[0])
    out = tuple(ranked[rows, kk] for kk in ks)
    return out[0] if len(ks) == 1 else out
