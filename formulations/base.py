"""The interface every Step-1 formulation implements.

A formulation is an algorithm with parameters (scikit-learn style): ``__init__`` only stores
its keyword arguments, and ``solve(problem)`` works for any problem. It returns a
:class:`traffic_opt.Schedule` whatever happens: a solver failure, a time-out or an
infeasibility is a status with a message, never an exception and never ``None``.
"""

from __future__ import annotations

import inspect
import time
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from traffic_opt.errors import InfeasibleError, ProblemError
from traffic_opt.precedence import heuristic_order
from traffic_opt.problem import Problem
from traffic_opt.schedule import Schedule, Status

__all__ = ["Formulation"]


class Formulation(ABC):
    """Base class of the Step-1 formulations.

    Subclasses define ``name`` and ``_solve`` and declare their parameters as keyword
    arguments of ``__init__`` that are stored under the same names. The common ones:

    Parameters
    ----------
    backend
        Solver backend name (formulation-specific; ``None`` picks the default).
    time_limit_s
        Wall-clock budget of the solver call (``None``: no limit).
    verbose
        Let the solver print its log.
    """

    name: ClassVar[str] = ""

    def __init__(self, *, backend: str | None = None, time_limit_s: float | None = None,
                 verbose: bool = False):
        self.backend = backend
        self.time_limit_s = time_limit_s
        self.verbose = verbose

    # ---- parameters ------------------------------------------------------------------------

    @classmethod
    def _param_names(cls) -> list[str]:
        names = []
        for klass in cls.__mro__:
            if klass is object or "__init__" not in vars(klass):
                continue
            for p in inspect.signature(klass.__init__).parameters.values():
                if p.name != "self" and p.kind == p.KEYWORD_ONLY and p.name not in names:
                    names.append(p.name)
        return names

    def get_params(self) -> dict:
        """The formulation's parameters as a dict (enough to rebuild it)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params) -> Formulation:
        """Change parameters in place (unknown names raise ``TypeError``); returns self."""
        known = set(self._param_names())
        for key, value in params.items():
            if key not in known:
                raise TypeError(
                    f"{type(self).__name__} has no parameter {key!r}; known: {sorted(known)}"
                )
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # ---- solving ---------------------------------------------------------------------------

    def solve(
        self,
        problem: Problem,
        *,
        warm_start: Schedule | None = None,
        order: np.ndarray | None = None,
    ) -> Schedule:
        """Solve ``problem`` and return a :class:`Schedule` (check its ``status``).

        Parameters
        ----------
        problem
            The problem.
        warm_start
            A feasible schedule to start from (used by the nonlinear formulations).
        order
            A crossing order to impose (index of the first vehicle per conflict); formulations
            that choose the order themselves ignore it, the others use the heuristic if absent.
        """
        if not isinstance(problem, Problem):
            raise ProblemError(f"expected a Problem, got {type(problem).__name__}")
        if order is not None:
            order = _check_order(problem, order)
        t0 = time.perf_counter()
        try:
            result = self._solve(problem, warm_start=warm_start, order=order)
        except InfeasibleError as exc:
            return Schedule(
                problem,
                Status.INFEASIBLE,
                formulation=self.name,
                backend=str(self.backend or ""),
                message=str(exc),
                extra={"diagnosis": exc},
            )
        except ProblemError:
            raise
        except Exception as exc:  # a backend crashed: report it as a status, in words
            return Schedule(
                problem,
                Status.ERROR,
                formulation=self.name,
                backend=str(self.backend or ""),
                solve_time_s=time.perf_counter() - t0,
                message=f"the {self.name} solver failed: {type(exc).__name__}: {exc}",
            )
        return result

    @abstractmethod
    def _solve(
        self, problem: Problem, *, warm_start: Schedule | None, order: np.ndarray | None
    ) -> Schedule:
        """Formulation-specific solve; may raise InfeasibleError with a diagnosis."""

    # ---- helpers for subclasses ------------------------------------------------------------

    @staticmethod
    def _timed_heuristic(problem: Problem, order: np.ndarray | None):
        """The imposed order, or the heuristic's (with its run time)."""
        if order is not None:
            return order, 0.0
        t0 = time.perf_counter()
        order = heuristic_order(problem)
        return order, time.perf_counter() - t0


def _check_order(problem: Problem, order) -> np.ndarray:
    order = np.asarray(order, dtype=int)
    if order.shape != (problem.n_conflicts,):
        raise ProblemError(
            f"order must have one entry per conflict ({problem.n_conflicts}), got shape "
            f"{order.shape}",
            "order",
        )
    veh = problem.conflict_vehicles
    bad = np.flatnonzero((veh[:, 0] != order) & (veh[:, 1] != order))
    if bad.size:
        c = int(bad[0])
        raise ProblemError(f"vehicle {order[c]} is not in conflict {c}", f"order[{c}]")
    return order
