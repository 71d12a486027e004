"""Mean squared displacement of cell centres (MODEL §7) and the effective diffusion coefficient.

Two definitions are offered:

``origin="first"`` (the paper's, default)
    ``MSD(t_m) = (1/N) Σ_i |r_i(t_m) − r_i(t_0)|²``: displacement from the first frame only.
``origin="window"``
    the time-averaged MSD over every time origin,
    ``MSD(m) = (1/N) Σ_i 1/(F−m) Σ_{k=0}^{F−m−1} |r_i(k+m) − r_i(k)|²``, the definition of
    ``freud.msd.MSD(mode="window")``, computed with FFTs in O(F log F) (Calandrini et al. 2011,
    nMoldyn). It assumes equally spaced frames: lag ``m`` means ``m`` frame intervals.

Positions must be unwrapped (mpfield's ``/com`` is unwrapped by construction, MODEL §7).
"""

from __future__ import annotations

import numpy as np

from ._util import check_array, check_compute_done

__all__ = ["msd", "d_diff", "MSD"]

_ORIGINS = ("first", "window")


def msd(com, origin="first", drift=False):
    """Mean squared displacement of the cell centres, averaged over cells.

    Parameters
    ----------
    com : (n_frames, n_cells, 2) array_like of float
        Unwrapped centres of mass ``r_i(t)`` [sites], frames equally spaced in time
        (``dt_out`` apart) for ``origin="window"``.
    origin : {"first", "window"}
        ``"first"``: MSD from the first frame, the paper's ``MSD(t)`` (MODEL §7).
        ``"window"``: average over all time origins (equal to ``freud.msd.MSD(mode="window")``).
    drift : bool
        If True, subtract the tissue's centre-of-mass motion first: ``r_i(t) → r_i(t) − R(t)`` with
        ``R(t) = (1/n_cells) Σ_i r_i(t)``. Off by default, as in the paper. With one cell the
        result is then identically zero.

    Returns
    -------
    msd : (n_frames,) ndarray of float64
        ``MSD`` at lag ``t_m − t_0`` (``origin="first"``) or at lag ``m`` frames (``"window"``)
        [sites²]; ``msd[0] = 0`` exactly in both modes.

    Notes
    -----
    The window mode uses ``MSD(m) = S1(m) − 2 S2(m)`` with ``S1`` from a running sum of
    ``|r(k)|²`` and ``S2`` the position autocorrelation from a zero-padded FFT. Each cell's
    trajectory is first shifted by its time-averaged position (the window MSD is invariant under a
    constant shift per cell); this keeps the cancellation in ``S1 − 2 S2`` small. Round-off is of
    order ``1e-16 · n_frames · max_i var(r_i)`` in absolute terms.
    """
    if origin not in _ORIGINS:
        raise ValueError(f"origin must be one of {_ORIGINS}, got {origin!r}")
    r = check_array(com, shape=(None, None, 2), dtype=np.float64, name="com", finite=True)
    n_frames, n_cells, _ = r.shape
    if n_cells == 0:
        raise ValueError("com has no cells (shape[1] == 0)")
    if n_frames == 0:
        return np.zeros(0)
    if drift:
        r = r - r.mean(axis=1, keepdims=True)
    if origin == "first":
        d = r - r[0]
        out = np.einsum("fnk,fnk->f", d, d) / n_cells
        out[0] = 0.0
        return out
    return _msd_window(r)


def _msd_window(r):
    """Window MSD of unwrapped positions r (F, N, 2) float64, averaged over cells; see msd()."""
    n_frames, n_cells, _ = r.shape
    r = r - r.mean(axis=0, keepdims=True)                 # per-cell shift: result unchanged
    lag = np.arange(n_frames)
    n_origins = (n_frames - lag).astype(np.float64)       # F − m windows of length m
    # S1(m) = 1/(F−m) Σ_{k=0}^{F−m−1} (|r(k+m)|² + |r(k)|²); D is linear, so average over cells first
    D = np.einsum("fnk,fnk->f", r, r) / n_cells
    pair_sum = np.concatenate(([0.0], np.cumsum(D[:-1] + D[::-1][:-1])))
    S1 = (2.0 * D.sum() - pair_sum) / n_origins
    # S2(m) = 1/(F−m) Σ_k r(k)·r(k+m): autocorrelation via FFT, zero-padded to 2F (no wrap-around)
    X = np.fft.rfft(r, n=2 * n_frames, axis=0)            # (F+1, N, 2) complex
    power = (X.real**2 + X.imag**2).sum(axis=2).mean(axis=1)
    S2 = np.fft.irfft(power, n=2 * n_frames)[:n_frames] / n_origins
    out = S1 - 2.0 * S2
    out[0] = 0.0
    return out


def d_diff(t, msd):
    """Effective diffusion coefficient ``D_diff = MSD(T) / (4 T)`` (MODEL §7), at the last frame.

    Parameters
    ----------
    t : (n_frames,) array_like of float
        Measurement times [time], increasing, ``t[0] = 0`` (the frame the MSD is measured from).
    msd : (n_frames,) array_like of float
        ``MSD(t)`` from :func:`msd` with ``origin="first"`` [sites²].

    Returns
    -------
    D : float
        ``msd[-1] / (4 (t[-1] − t[0]))`` [sites² / time]. ``T`` is the elapsed time since
        the first frame, which equals ``t[-1]`` when ``t[0] = 0``.

    Raises
    ------
    ValueError
        Fewer than two frames, mismatched lengths, or ``T <= 0``.
    """
    t = check_array(t, ndim=1, dtype=np.float64, name="t", finite=True)
    m = check_array(msd, shape=(t.shape[0],), dtype=np.float64, name="msd", finite=True)
    if t.shape[0] < 2:
        raise ValueError(f"d_diff needs at least 2 frames, got {t.shape[0]}")
    T = t[-1] - t[0]
    if not T > 0:
        raise ValueError(f"d_diff needs t[-1] > t[0], got t[0]={t[0]!r}, t[-1]={t[-1]!r}")
    return float(m[-1] / (4.0 * T))


class MSD:
    """Compute object for :func:`msd` (STYLE H7).

    Parameters
    ----------
    origin : {"first", "window"}
        See :func:`msd`.
    drift : bool
        Subtract the tissue's centre-of-mass motion; see :func:`msd`.

    Examples
    --------
    >>> MSD("window").compute(com).msd          # doctest: +SKIP
    """

    def __init__(self, origin="first", drift=False):
        if origin not in _ORIGINS:
            raise ValueError(f"origin must be one of {_ORIGINS}, got {origin!r}")
        self.origin, self.drift = origin, bool(drift)
        self._msd = None

    def compute(self, com):
        """com: (n_frames, n_cells, 2) float, unwrapped centres [sites]. Returns self."""
        self._msd = msd(com, origin=self.origin, drift=self.drift)
        return self

    @property
    def msd(self):
        """(n_frames,) float64: the mean squared displacement [sites²]."""
        return check_compute_done(self._msd, "MSD", "msd")

    def __repr__(self):
        return f"MSD(origin={self.origin!r}, drift={self.drift!r})"
