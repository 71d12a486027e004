"""Input checking shared by the analysis functions (STYLE H7: one ``check_array``)."""

from __future__ import annotations

import numpy as np

__all__ = ["check_array"]


def check_array(a, *, ndim=None, shape=None, dtype=None, name="array", finite=False):
    """Convert ``a`` to a NumPy array and check its dimensions, shape and dtype.

    Parameters
    ----------
    a : array_like
        The input.
    ndim : int, optional
        Required number of dimensions.
    shape : tuple of (int or None), optional
        Required shape; ``None`` entries match any length. Implies ``ndim = len(shape)``.
    dtype : numpy dtype-like, optional
        Dtype of the returned array. An integer target accepts only integer (or boolean) input,
        never silently truncated floats; a real float target rejects complex input.
    name : str
        Name of the argument, used in error messages.
    finite : bool
        If True, raise when the array contains NaN or infinity.

    Returns
    -------
    out : ndarray
        ``a`` as an array of ``dtype`` (no copy when it already is one).

    Raises
    ------
    ValueError
        Wrong number of dimensions or shape (the message gives expected and actual shape), or
        non-finite values when ``finite`` is set.
    TypeError
        Input dtype that cannot be converted safely to ``dtype``.
    """
    arr = np.asarray(a)
    if dtype is not None:
        target = np.dtype(dtype)
        kind = arr.dtype.kind
        if target.kind in "iu" and kind not in "iub":
            raise TypeError(f"{name} must be an integer array, got dtype {arr.dtype}")
        if target.kind == "f" and kind not in "iubf":
            raise TypeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
        if target.kind == "c" and kind not in "iubfc":
            raise TypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
        arr = arr.astype(target, copy=False)
    if shape is not None:
        ndim = len(shape)
    if ndim is not None and arr.ndim != ndim:
        want = f"shape {_fmt_shape(shape)}" if shape is not None else f"{ndim} dimension(s)"
        raise ValueError(f"{name} must have {want}, got shape {arr.shape}")
    if shape is not None:
        for want, got in zip(shape, arr.shape):
            if want is not None and want != got:
                raise ValueError(f"{name} must have shape {_fmt_shape(shape)}, "
                                 f"got shape {arr.shape}")
    if finite and arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _fmt_shape(shape):
    """(None, 3) -> '(*, 3)'; (5,) -> '(5,)'."""
    inner = ", ".join("*" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def check_compute_done(value, owner, attr):
    """Return ``value``; raise RuntimeError naming ``owner.attr`` when it is None (not computed)."""
    if value is None:
        raise RuntimeError(f"{owner}.{attr} read before compute()")
    return value
