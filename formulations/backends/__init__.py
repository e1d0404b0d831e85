"""Linear and mixed-integer solver backends, one small file each, behind one registry.

Every backend takes a :class:`LinearProgram` and returns a :class:`LinearResult` whose
status is a :class:`traffic_opt.Status`. The registry below is the only place that knows
the names; modules are imported lazily so a missing optional solver fails only when used.
Other code adds and removes backends through :func:`register`, :func:`unregister` and the
context manager :func:`registered`, never by editing the registry itself.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from traffic_opt.errors import SolverError
from traffic_opt.schedule import Status

__all__ = [
    "LinearProgram",
    "LinearResult",
    "available",
    "get",
    "register",
    "registered",
    "rows_near",
    "solve",
    "unregister",
]


@dataclass(frozen=True)
class LinearProgram:
    """minimise ``c @ x`` s.t. ``row_lo ≤ A x ≤ row_hi``, ``lo ≤ x ≤ hi``, some x integer.

    For a MIP, ``mip_rel_gap``/``mip_abs_gap`` are the gaps at which the search may stop
    (``None``: the solver's default), ``mip_max_solutions`` the number of improving
    solutions after which it stops (``None``: no such limit) and ``start`` a feasible point
    to start from (a MIP start; backends that cannot use one ignore it).

    ``basic_columns`` and ``nonbasic_rows`` (boolean masks, as many of each) describe a
    dual-feasible starting basis for an LP: those columns basic, those rows at their bound,
    every other column at its lower bound and every other row basic (the fixed-order LP's
    checkpoint times, :mod:`formulations.checkpoints`). Backends that cannot use one ignore
    it.

    ``lazy_rows`` (boolean mask over the rows) marks rows a backend may leave out until a
    solution violates them (the ``direct`` backend adds them in rounds, see
    :mod:`formulations.backends.highs_direct`); the optimum is the same, as the last round's
    solution satisfies every row and is optimal for a subset of them. Backends that cannot
    add rows solve them all.
    """

    c: np.ndarray
    a: sp.csr_matrix
    row_lo: np.ndarray
    row_hi: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    integer: np.ndarray | None = None  # boolean mask of integer columns
    mip_rel_gap: float | None = None
    mip_abs_gap: float | None = None
    mip_max_solutions: int | None = None
    start: np.ndarray | None = None
    basic_columns: np.ndarray | None = None
    nonbasic_rows: np.ndarray | None = None
    lazy_rows: np.ndarray | None = None

    @property
    def n_variables(self) -> int:
        return int(self.c.size)

    @property
    def n_constraints(self) -> int:
        return int(self.a.shape[0])


@dataclass(frozen=True)
class LinearResult:
    status: Status
    x: np.ndarray | None
    objective: float = float("nan")
    build_time_s: float = 0.0
    solve_time_s: float = 0.0
    mip_gap: float = float("nan")
    message: str = ""
    extra: dict = field(default_factory=dict)
    bound: float = float("nan")  # a MIP's proven lower bound on the objective (dual bound)


def rows_near(a: sp.csr_matrix, bad: np.ndarray, width: int) -> np.ndarray:
    """The rows of ``a`` whose first column lies within ``width`` columns of the first
    column of a row of the mask ``bad`` (those included): where a lazy row binds, its
    neighbours along the same path usually do too."""
    nnz = np.diff(a.indptr)
    first = np.where(nnz > 0, a.indices[np.minimum(a.indptr[:-1], max(a.nnz - 1, 0))], 0)
    mark = np.zeros(a.shape[1] + 2 * width + 2, dtype=np.int64)
    np.add.at(mark, first[bad], 1)
    np.add.at(mark, first[bad] + 2 * width + 1, -1)
    return np.cumsum(mark)[first + width] > 0


# name -> "module:function" (or the function itself, once registered as such)
_REGISTRY: dict[str, str | Callable[..., LinearResult]] = {
    "direct": "formulations.backends.highs_direct:solve",
    "highs": "formulations.backends.cvxpy_backend:solve_highs",
    "clarabel": "formulations.backends.cvxpy_backend:solve_clarabel",
    "clp": "formulations.backends.clp:solve",  # optional: pip install "traffic_opt[clp]"
}


def get(name: str) -> Callable[..., LinearResult]:
    """The solve function of backend ``name`` (:class:`SolverError` if unknown or missing)."""
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise SolverError(
            f"unknown backend {name!r}; known: {', '.join(sorted(_REGISTRY))}"
        ) from None
    if callable(entry):
        return entry
    module, func = entry.split(":")
    try:
        return getattr(importlib.import_module(module), func)
    except ImportError as exc:
        raise SolverError(f"backend {name!r} is not installed ({exc.name})") from None


def available() -> list[str]:
    """Names of the backends whose solver is installed, sorted."""
    out = []
    for name in sorted(_REGISTRY):
        try:
            get(name)
        except SolverError:
            continue
        out.append(name)
    return out


def register(
    name: str, backend: str | Callable[..., LinearResult], *, overwrite: bool = False
) -> None:
    """Add a backend: a ``"module:function"`` string (imported when first used) or a function
    ``f(program, *, time_limit_s, verbose) -> LinearResult``.

    Raises ``ValueError`` for an empty or already registered name (unless ``overwrite``) and
    ``TypeError`` for anything else than a string or a callable.
    """
    if not isinstance(name, str) or not name:
        raise ValueError("a backend name must be a non-empty string")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"a backend named {name!r} is already registered")
    if not (isinstance(backend, str) or callable(backend)):
        raise TypeError("register() takes a 'module:function' string or a function")
    _REGISTRY[name] = backend


def unregister(name: str) -> None:
    """Remove backend ``name`` (:class:`SolverError` if there is none)."""
    if name not in _REGISTRY:
        raise SolverError(f"unknown backend {name!r}; known: {', '.join(sorted(_REGISTRY))}")
    del _REGISTRY[name]


@contextmanager
def registered(
    name: str, backend: str | Callable[..., LinearResult], *, overwrite: bool = False
) -> Iterator[None]:
    """Register a backend for the duration of a ``with`` block, then restore the registry."""
    previous = _REGISTRY.get(name)
    register(name, backend, overwrite=overwrite)
    try:
        yield
    finally:
        if previous is None:
            _REGISTRY.pop(name, None)
        else:
            _REGISTRY[name] = previous


def solve(
    program: LinearProgram,
    backend: str = "direct",
    *,
    time_limit_s: float | None = None,
    verbose: bool = False,
) -> LinearResult:
    """Solve ``program`` with the named backend."""
    return get(backend)(program, time_limit_s=time_limit_s, verbose=verbose)
