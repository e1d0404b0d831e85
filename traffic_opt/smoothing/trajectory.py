"""Piecewise-quintic trajectories ``s(t)`` and the exact polynomial tools behind them.

A :class:`Trajectory` is the Step-2 output for one vehicle: contiguous pieces
``[knots[k], knots[k+1]]`` with ``s(t) = Σ_m c_m (t − knots[k])^m``, ``s`` the arc length from
the start of the vehicle's path. Peaks and the jerk cost are computed exactly (roots of the
next derivative, closed-form integrals), never by sampling, so that the verifier and the
metrics can rely on them.

The module-level helpers work on many pieces at once: coefficient arrays ``(n, d+1)`` in
ascending order, one row per piece.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError

__all__ = [
    "Trajectory",
    "piece_jerk_cost",
    "piece_range",
    "poly_derivative",
    "poly_eval",
    "real_roots_unit",
]

_DEG = 5


def poly_derivative(coeffs: np.ndarray, k: int) -> np.ndarray:
    """Ascending coefficients of the ``k``-th derivative, same width (zero padded)."""
    c = np.asarray(coeffs, dtype=float)
    if k == 0:
        return c
    d = c.shape[-1]
    out = np.zeros_like(c)
    out[..., : d - k] = c[..., k:] * _falling(d, k)
    return out


@functools.cache
def _falling(d: int, k: int) -> np.ndarray:
    """Derivative factors m!/(m−k)! for m = k..d−1."""
    out = np.array([math.perm(m, k) for m in range(k, d)], dtype=float)
    out.setflags(write=False)
    return out


def poly_eval(coeffs: np.ndarray, t, derivative: int = 0) -> np.ndarray:
    """Evaluate polynomials (ascending coefficients, last axis) at ``t`` by Horner's rule.

    ``coeffs`` has shape ``(..., d+1)`` and ``t`` broadcasts against ``coeffs[..., 0]``.
    """
    c = poly_derivative(coeffs, derivative)
    t = np.asarray(t, dtype=float)
    out = np.zeros(np.broadcast_shapes(c.shape[:-1], t.shape))
    for m in range(c.shape[-1] - 1 - derivative, -1, -1):
        out = out * t + c[..., m]
    return out


def real_roots_unit(q: np.ndarray, imag_tol: float = 1e-6) -> np.ndarray:
    """Real roots in ``[0, 1]`` of many polynomials at once.

    Parameters
    ----------
    q
        Ascending coefficients, shape ``(n, d+1)``; rows may have a lower true degree.
    imag_tol
        Roots with ``|imag|`` up to this are taken as real: a double root often comes out of
        the eigenvalue solver as a close complex pair, and an extra candidate is harmless
        wherever the roots are used as candidate extrema.

    Returns
    -------
    ndarray, shape ``(n, d)``
        The roots in ``[0, 1]``, ``nan`` where a row has fewer.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n, w = q.shape
    d = w - 1
    out = np.full((n, max(d, 1)), np.nan)
    if d < 1 or n == 0:
        return out
    scale = np.max(np.abs(q), axis=1, keepdims=True)
    scale[scale == 0] = 1.0
    qn = q / scale
    # effective degree: drop leading coefficients that cannot move a root in [0, 1] by more
    # than rounding (the polynomial is evaluated on u ∈ [0, 1], so |q_m u^m| ≤ |q_m|)
    big = np.abs(qn) > 1e-13
    if big[:, -1].all():  # the common case: every row has full degree
        groups = [(d, slice(None))]
    else:
        deg = np.where(big.any(axis=1), d - np.argmax(big[:, ::-1], axis=1), 0)
        groups = [(e, np.flatnonzero(deg == e)) for e in range(1, d + 1)]
    for e, rows in groups:
        a = qn[rows, : e + 1]
        if a.shape[0] == 0:
            continue
        if e == 1:
            r = (-a[:, 0] / a[:, 1])[:, None].astype(complex)
        elif e == 3:
            r = _cubic_roots(a)
        else:
            comp = np.zeros((a.shape[0], e, e))
            comp[:, 0, :] = -a[:, e - 1 :: -1] / a[:, e : e + 1]
            comp[:, np.arange(1, e), np.arange(e - 1)] = 1.0
            r = np.linalg.eigvals(comp)
        re = r.real
        ok = (np.abs(r.imag) <= imag_tol * (1.0 + np.abs(re))) & (re >= -1e-12) & (re <= 1 + 1e-12)
        out[rows, :e] = np.where(ok, np.clip(re, 0.0, 1.0), np.nan)
    return out


def _cubic_roots(a: np.ndarray) -> np.ndarray:
    """Real roots of cubics (ascending ``(m, 4)``, leading coefficient nonzero), ``nan`` padded.

    Closed form (trigonometric for three real roots, Cardano for one), polished by two Newton
    steps; several times faster than batched eigenvalues for the many small cubics of the
    speed checks. A double root may come out as one root: it is not a sign change of the
    derivative, hence never an extremum, so a missing copy is harmless for :func:`piece_range`.
    """
    b, c, d = a[:, 2] / a[:, 3], a[:, 1] / a[:, 3], a[:, 0] / a[:, 3]
    p = c - b * b / 3
    q = (2 * b * b * b - 9 * b * c) / 27 + d
    disc = (q / 2) ** 2 + (p / 3) ** 3
    three = disc < 0
    out = np.full((a.shape[0], 3), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = 2 * np.sqrt(np.where(three, -p / 3, 0.0))
        arg = np.clip(np.where(three, 3 * q / (p * m + (m == 0)), 0.0), -1.0, 1.0)
        theta = np.arccos(arg) / 3
        for k in range(3):
            out[:, k] = np.where(three, m * np.cos(theta - 2 * np.pi * k / 3), np.nan)
        sq = np.sqrt(np.where(three, 0.0, disc))
        one = np.cbrt(-q / 2 + sq) + np.cbrt(-q / 2 - sq)
    out[:, 0] = np.where(three, out[:, 0], one)
    x = out - (b / 3)[:, None]
    for _ in range(2):
        f = ((x + b[:, None]) * x + c[:, None]) * x + d[:, None]
        fp = (3 * x + 2 * b[:, None]) * x + c[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            x = np.where(np.abs(fp) > 0, x - f / fp, x)
    return x.astype(complex)


def _scaled(coeffs: np.ndarray, h: np.ndarray, derivative: int) -> np.ndarray:
    """Coefficients of ``d^k s/dt^k (h u)`` in ``u`` (ascending), for ``u ∈ [0, 1]``."""
    c = poly_derivative(coeffs, derivative)
    return c * np.asarray(h, dtype=float)[:, None] ** np.arange(c.shape[1])


def piece_range(coeffs: np.ndarray, h: np.ndarray, derivative: int = 0, *, return_times=False):
    """Exact minimum and maximum of ``d^k s/dt^k`` over every piece ``[0, h]``.

    Candidates are the piece ends and the real roots of the next derivative inside it.

    Parameters
    ----------
    coeffs
        Ascending coefficients in the local time ``t − t0``, shape ``(n, 6)``.
    h
        Piece durations, shape ``(n,)``.
    derivative
        0 (position) … 5.

    return_times
        Also return the local times of the minimum and of the maximum.

    Returns
    -------
    (ndarray, ndarray) or (ndarray, ndarray, ndarray, ndarray)
        Per-piece minimum and maximum, each of shape ``(n,)`` (then their times).
    """
    coeffs = np.atleast_2d(np.asarray(coeffs, dtype=float))
    if not 0 <= derivative <= _DEG:
        raise ValueError(f"derivative must be 0..{_DEG}, got {derivative}")
    f = _scaled(coeffs, h, derivative)[:, : _DEG + 1 - derivative]
    if derivative < _DEG:
        df = f[:, 1:] * np.arange(1, f.shape[1])
        u = real_roots_unit(df)
    else:
        u = np.empty((coeffs.shape[0], 0))
    u = np.concatenate([np.zeros((u.shape[0], 1)), np.ones((u.shape[0], 1)), u], axis=1)
    u = np.nan_to_num(u, nan=0.0)
    vals = poly_eval(f[:, None, :], u)
    if not return_times:
        return vals.min(axis=1), vals.max(axis=1)
    rows = np.arange(u.shape[0])
    i_lo, i_hi = vals.argmin(axis=1), vals.argmax(axis=1)
    h = np.broadcast_to(np.asarray(h, dtype=float), rows.shape)
    return vals[rows, i_lo], vals[rows, i_hi], u[rows, i_lo] * h, u[rows, i_hi] * h


# --------------------------------------------------------------------------------------------
# Trajectory
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One vehicle's piecewise-quintic arc length ``s(t)``.

    Parameters
    ----------
    knots_s
        Piece boundaries, strictly increasing, shape ``(K+1,)``.
    coeffs
        ``(K, 6)``; on piece ``k``, ``s(t) = Σ_m coeffs[k, m] (t − knots_s[k])^m``.

    Notes
    -----
    Before ``knots_s[0]`` the vehicle stands at ``coeffs[0, 0]`` and after ``knots_s[-1]`` at
    its final position: there every derivative is zero.
    """

    knots_s: np.ndarray
    coeffs: np.ndarray

    def __post_init__(self):
        knots = np.array(self.knots_s, dtype=float)
        coeffs = np.array(self.coeffs, dtype=float)
        if knots.ndim != 1 or knots.size < 2:
            raise ValueError("knots_s must be one-dimensional with at least two entries")
        if coeffs.shape != (knots.size - 1, _DEG + 1):
            raise ValueError(f"coeffs has shape {coeffs.shape}, expected ({knots.size - 1}, 6)")
        if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(coeffs))):
            raise ValueError("knots_s and coeffs must be finite")
        if np.any(np.diff(knots) <= 0):
            raise ValueError("knots_s must be strictly increasing")
        knots.setflags(write=False)
        coeffs.setflags(write=False)
        object.__setattr__(self, "knots_s", knots)
        object.__setattr__(self, "coeffs", coeffs)

    @classmethod
    def _trusted(cls, knots_s: np.ndarray, coeffs: np.ndarray) -> Trajectory:
        """Build without validation, for smoothers whose output is valid by construction."""
        self = object.__new__(cls)
        knots_s = np.array(knots_s, dtype=float)
        coeffs = np.array(coeffs, dtype=float)
        knots_s.setflags(write=False)
        coeffs.setflags(write=False)
        object.__setattr__(self, "knots_s", knots_s)
        object.__setattr__(self, "coeffs", coeffs)
        return self

    # ---- basic -----------------------------------------------------------------------------

    @property
    def t_start(self) -> float:
        return float(self.knots_s[0])

    @property
    def t_end(self) -> float:
        return float(self.knots_s[-1])

    @property
    def n_pieces(self) -> int:
        return int(self.coeffs.shape[0])

    @property
    def durations_s(self) -> np.ndarray:
        return np.diff(self.knots_s)

    @property
    def s_end_m(self) -> float:
        """Arc length at the end of the last piece."""
        return float(poly_eval(self.coeffs[-1], self.durations_s[-1]))

    def __call__(self, t, derivative: int = 0) -> np.ndarray:
        """``d^k s/dt^k`` at time(s) ``t`` (vectorised; a scalar in gives a 0-d array)."""
        if not 0 <= derivative <= _DEG:
            raise ValueError(f"derivative must be 0..{_DEG}, got {derivative}")
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.knots_s, t, side="right") - 1, 0, self.n_pieces - 1)
        out = poly_eval(self.coeffs[k], t - self.knots_s[k], derivative)
        before, after = t < self.knots_s[0], t > self.knots_s[-1]
        if derivative == 0:
            out = np.where(before, self.coeffs[0, 0], np.where(after, self.s_end_m, out))
        else:
            out = np.where(before | after, 0.0, out)
        return out

    # ---- exact figures ---------------------------------------------------------------------

    def range(self, derivative: int = 0) -> tuple[float, float]:
        """Exact (min, max) of ``d^k s/dt^k`` over ``[t_start, t_end]``."""
        lo, hi = piece_range(self.coeffs, self.durations_s, derivative)
        return float(lo.min()), float(hi.max())

    def peak_abs(self, derivative: int) -> float:
        """Exact ``max |d^k s/dt^k|`` over the trajectory (roots of the next derivative)."""
        lo, hi = self.range(derivative)
        return max(abs(lo), abs(hi))

    def jerk_cost(self) -> float:
        """Exact ``∫ j(t)² dt`` over all pieces, in m²/s⁵."""
        return float(piece_jerk_cost(self.coeffs, self.durations_s).sum())

    # ---- JSON ------------------------------------------------------------------------------

    def to_json(self) -> list[dict]:
        """Pieces as ``[{"t0", "t1", "coeffs": [6 floats]}, ...]``."""
        k = self.knots_s.tolist()
        return [
            {"t0": k[i], "t1": k[i + 1], "coeffs": row}
            for i, row in enumerate(self.coeffs.tolist())
        ]

    @classmethod
    def from_json(cls, pieces, path: str = "trajectory") -> Trajectory:
        """Read the list written by :meth:`to_json`; errors name e.g. ``path[5].coeffs``.

        Raises
        ------
        ProblemError
            For a non-list, an empty list, a piece that is not an object, missing or
            non-finite numbers, ``coeffs`` of the wrong length, ``t1 <= t0`` or pieces that
            are not contiguous.
        """
        if not isinstance(pieces, list):
            raise ProblemError(f"expected a list of pieces, got {type(pieces).__name__}", path)
        if not pieces:
            raise ProblemError("a trajectory needs at least one piece", path)
        knots = np.empty(len(pieces) + 1)
        coeffs = np.empty((len(pieces), _DEG + 1))
        for k, piece in enumerate(pieces):
            where = f"{path}[{k}]"
            if not isinstance(piece, dict):
                raise ProblemError(f"expected an object, got {type(piece).__name__}", where)
            t0 = _number(piece, "t0", where)
            t1 = _number(piece, "t1", where)
            if not t1 > t0:
                raise ProblemError(f"t1 ({t1}) must be greater than t0 ({t0})", f"{where}.t1")
            if k and abs(t0 - knots[k]) > 1e-9 * max(1.0, abs(t0)):
                raise ProblemError(
                    f"pieces must be contiguous: t0 = {t0} but the previous piece ends at "
                    f"{knots[k]}",
                    f"{where}.t0",
                )
            c = piece.get("coeffs")
            if not isinstance(c, list) or len(c) != _DEG + 1:
                got = f"{len(c)} entries" if isinstance(c, list) else type(c).__name__
                raise ProblemError(f"expected a list of 6 numbers, got {got}", f"{where}.coeffs")
            for m, x in enumerate(c):
                if not _finite(x):
                    raise ProblemError(f"expected a finite number, got {_show(x)}",
                                       f"{where}.coeffs")
                coeffs[k, m] = x
            if k == 0:
                knots[0] = t0
            knots[k + 1] = t1
        return cls(knots, coeffs)

    def __repr__(self) -> str:
        return (
            f"Trajectory({self.n_pieces} pieces, t = [{self.t_start:.6g}, {self.t_end:.6g}] s, "
            f"s = [{self.coeffs[0, 0]:.6g}, {self.s_end_m:.6g}] m)"
        )


def piece_jerk_cost(coeffs: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Exact ``∫_0^h j² dt`` per piece (jerk ``p0 + p1 t + p2 t²``, closed-form square)."""
    c = np.atleast_2d(np.asarray(coeffs, dtype=float))
    h = np.asarray(h, dtype=float)
    p0, p1, p2 = 6.0 * c[:, 3], 24.0 * c[:, 4], 60.0 * c[:, 5]
    return h * (
        p0 * p0
        + h * (p0 * p1 + h * ((p1 * p1 + 2 * p0 * p2) / 3 + h * (p1 * p2 / 2 + h * p2 * p2 / 5)))
    )


def _number(d: dict, key: str, where: str) -> float:
    if key not in d:
        raise ProblemError("missing field", f"{where}.{key}")
    x = d[key]
    if not _finite(x):
        raise ProblemError(f"expected a finite number, got {_show(x)}", f"{where}.{key}")
    return float(x)


def _finite(x) -> bool:
    """A JSON number that is a finite float (json.loads gives an int for 400 digits)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def _show(x) -> str:
    text = repr(x)
    return text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"
