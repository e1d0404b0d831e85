"""Linear and mixed-integer solver backends, one small file each, behind one registry.

Every backend takes a :class:`LinearProgram` and returns a :class:`LinearResult` whose
status is a :class:`traffic_opt.Status`. The registry below is the only place that knows
the names; modules are imported lazily so a missing optional solver fails only when used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from traffic_opt.errors import SolverError
from traffic_opt.schedule import Status

__all__ = ["LinearProgram", "LinearResult", "available", "get", "solve"]


@dataclass(frozen=True)
class LinearProgram:
    """minimise ``c @ x`` s.t. ``row_lo ≤ A x ≤ row_hi``, ``lo ≤ x ≤ hi``, some x integer."""

    c: np.ndarray
    a: sp.csr_matrix
    row_lo: np.ndarray
    row_hi: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    integer: np.ndarray | None = None  # boolean mask of integer columns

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


# name -> "module:function"
_REGISTRY: dict[str, str] = {
    "direct": "formulations.backends.highs_direct:solve",
    "highs": "formulations.backends.cvxpy_backend:solve_highs",
    "clarabel": "formulations.backends.cvxpy_backend:solve_clarabel",
    "clp": "formulations.backends.clp:solve",  # optional: pip install "traffic_opt[clp]"
}


def get(name: str) -> Callable[..., LinearResult]:
    try:
        module, func = _REGISTRY[name].split(":")
    except KeyError:
        raise SolverError(
            f"unknown backend {name!r}; known: {', '.join(sorted(_REGISTRY))}"
        ) from None
    try:
        return getattr(importlib.import_module(module), func)
    except ImportError as exc:
        raise SolverError(f"backend {name!r} is not installed ({exc.name})") from None


def available() -> list[str]:
    out = []
    for name in sorted(_REGISTRY):
        try:
            get(name)
        except SolverError:
            continue
        out.append(name)
    return out


def solve(
    program: LinearProgram,
    backend: str = "direct",
    *,
    time_limit_s: float | None = None,
    verbose: bool = False,
) -> LinearResult:
    """Solve ``program`` with the named backend."""
    return get(backend)(program, time_limit_s=time_limit_s, verbose=verbose)
