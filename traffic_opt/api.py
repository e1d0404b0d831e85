"""The façade: ``solve`` (Step 1), ``smooth`` (Step 2) and ``plan`` (both, verified).

Formulations and smoothers are found by name through their registries, imported lazily.
Nothing returned here has failed verification: when a solver fails or runs out of time,
``solve`` falls back to the best verified schedule it has (status ``fallback``).
"""

from __future__ import annotations

import time

from .errors import InfeasibleError, ProblemError, SolverError
from .plans import Plan, PlanStatus
from .precedence import constructive_speeds, heuristic_order
from .problem import Problem
from .schedule import Schedule, Status
from .verification import verify

__all__ = ["plan", "smooth", "solve"]


def _formulation(formulation, options: dict):
    import formulations

    if isinstance(formulation, str):
        return formulations.create(formulation, options)
    if isinstance(formulation, formulations.Formulation):
        if options:
            import copy

            try:
                formulation = copy.copy(formulation).set_params(**options)
            except TypeError as exc:  # an unknown parameter: bad input, as with a name
                name = formulation.name or type(formulation).__name__
                raise ProblemError(f"bad option for formulation {name!r}: {exc}",
                                   "formulation") from None
        return formulation
    raise ProblemError(
        "formulation must be a registered name or a Formulation instance, got "
        f"{type(formulation).__name__}",
        "formulation",
    )


def _smoother(smoother, options: dict):
    """The smoother instance and its name; ``options`` build it (a name) or apply to a copy
    (an instance), as :func:`_formulation` does."""
    from . import smoothing

    if isinstance(smoother, str):
        return smoothing.create(smoother, options), smoother
    if not isinstance(smoother, smoothing.Smoother):
        raise ProblemError(
            "smoother must be a registered name or a Smoother instance, got "
            f"{type(smoother).__name__}",
            "smoother",
        )
    name = getattr(smoother, "name", "") or type(smoother).__name__
    if options:
        import copy

        known = smoother.get_params()
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise ProblemError(
                f"bad option for smoother {name!r}: {type(smoother).__name__} has no "
                f"parameter {unknown[0]!r}; known: {sorted(known)}",
                "smoother",
            )
        smoother = copy.copy(smoother)
        for key, value in options.items():
            setattr(smoother, key, value)
    return smoother, name


def solve(
    problem: Problem,
    formulation="lp",
    *,
    warm_start: Schedule | None = None,
    order=None,
    reference=None,
    fallback: bool = True,
    **options,
) -> Schedule:
    """Step 1: a verified piecewise-constant speed schedule.

    Parameters
    ----------
    problem
        The problem.
    formulation
        A registered name (``"lp"``, ``"qp"``, ``"nlp"``, ``"milp"``, see
        ``formulations.available()``) or a :class:`formulations.Formulation` instance.
    warm_start
        A schedule to start from (nonlinear formulations).
    order
        Impose a crossing order (first vehicle index per conflict) on fixed-order models.
    reference
        A :class:`formulations.Reference` to keep feasible and prefer (formulations with
        ``accepts_reference``, i.e. ``lp``; the others raise ``ProblemError``).
    fallback
        On a solver failure or time-out, return the best verified schedule available with
        status ``fallback`` instead of raising.
    **options
        Parameters of the formulation, e.g. ``backend="highs"``, ``time_limit_s=0.5``.

    Returns
    -------
    Schedule
        Verified; ``schedule.status`` tells how it was obtained.

    Raises
    ------
    ProblemError
        Bad input or options.
    InfeasibleError
        No schedule exists under these rules (with a diagnosis).
    SolverError
        The solver failed and no verified schedule could be built (or ``fallback=False``).
    """
    if not isinstance(problem, Problem):
        raise ProblemError(f"expected a Problem, got {type(problem).__name__}")
    model = _formulation(formulation, options)
    result = model.solve(problem, warm_start=warm_start, order=order, reference=reference)
    if result.ok:
        report = verify(problem, result)
        if report.ok:
            return result
        reason = f"the {model.name} schedule failed verification: {report.summary(3)}"
    else:
        reason = result.message or f"status {result.status.value}"
    if result.status == Status.INFEASIBLE and not fallback:
        raise _infeasible(problem, result, reason)
    if not fallback:
        raise SolverError(reason)
    return _fallback(problem, result, reason)


def _infeasible(problem: Problem, result: Schedule, reason: str) -> InfeasibleError:
    if result.diagnosis is not None:
        return result.diagnosis
    return InfeasibleError(reason)


def _fallback(problem: Problem, failed: Schedule, reason: str) -> Schedule:
    """The best verified schedule when the formulation did not deliver one."""
    candidates = []
    if failed.incumbent is not None and failed.incumbent.ok:
        candidates.append(failed.incumbent)
    t0 = time.perf_counter()
    diagnosis = None
    try:
        order = heuristic_order(problem)
        speeds = constructive_speeds(problem, order)
        candidates.append(
            Schedule(
                problem,
                Status.FALLBACK,
                speed_mps=speeds,
                order_first=order,
                formulation=failed.formulation,
                backend="constructive",
                heuristic_time_s=time.perf_counter() - t0,
            )
        )
    except InfeasibleError as exc:
        diagnosis = exc
    good = [c for c in candidates if verify(problem, c).ok]
    if not good and diagnosis is not None and failed.status != Status.INFEASIBLE:
        # The formulation chooses the order itself and proved nothing (e.g. IPOPT ended
        # locally infeasible), while the heuristic order is infeasible: before claiming
        # that no schedule exists, let the exact MILP find an order or prove there is none.
        import formulations

        # (without kinematic rows: the proof is about the zones and the speed bounds)
        # (and without the MILP's own diagnosis: the heuristic order's is the one given)
        exact = formulations.get("milp")(time_limit_s=30.0, kinematic=False,
                                         diagnose=False).solve(problem)
        if exact.ok and verify(problem, exact).ok:
            good = [exact]
        elif exact.status == Status.INFEASIBLE:
            diagnosis = InfeasibleError(
                f"no crossing order admits a schedule (proven by the MILP); for the "
                f"heuristic order: {diagnosis}",
                vehicles=diagnosis.vehicles,
                conflicts=diagnosis.conflicts,
            )
    if not good:
        iis = failed.diagnosis
        if diagnosis is not None and iis is not None and str(iis) != str(diagnosis):
            raise InfeasibleError(
                f"{diagnosis}. {iis}",
                vehicles=list(dict.fromkeys(diagnosis.vehicles + iis.vehicles)),
                conflicts=list(dict.fromkeys(diagnosis.conflicts + iis.conflicts)),
            )
        if diagnosis is not None:
            raise diagnosis
        if failed.status == Status.INFEASIBLE:
            raise _infeasible(problem, failed, reason)
        raise SolverError(f"{reason}; and no verified fallback schedule could be built")
    best = min(good, key=lambda s: s.mean_travel_time_s)
    return best.with_(
        status=Status.FALLBACK,
        objective=best.mean_travel_time_s,
        message=f"fallback ({best.backend or 'incumbent'}): {reason}",
        build_time_s=failed.build_time_s,
        solve_time_s=failed.solve_time_s,
    )


def smooth(schedule: Schedule, smoother="spline", **options) -> Plan:
    """Step 2: replace the piecewise-constant speeds by smooth trajectories and verify.

    Parameters
    ----------
    schedule
        A schedule with speeds (``schedule.ok``).
    smoother
        ``"spline"`` (default: boundary states chosen jointly by a QP for the least ∫ j²,
        within the vehicles' ``a_max``/``j_max`` where these segment times allow it),
        ``"paper"`` (the paper's §IV-B chaining of FixFix/three-phase pieces, which knows no
        limits), ``"none"`` (piecewise-linear s(t): its speed jumps at every knot, so a
        vehicle with ``a_max`` or ``j_max`` is ``limits_exceeded``), or an instance.
    **options
        Parameters of the smoother (for an instance, applied to a copy of it).

    Returns
    -------
    Plan
        Verified. ``plan.status`` is ``"limits_exceeded"`` when a vehicle's plan exceeds its
        acceleration or jerk limit (listed in ``plan.report``); ``plan.smoother_info`` and
        ``plan.smoother_timed_out`` come from the smoother's :class:`SmootherResult`.

    Raises
    ------
    ProblemError
        A schedule without speeds, an unknown smoother or a bad option (``exc.path`` is
        ``"smoother"``).
    SolverError
        If the smoothed plan fails a safety check (it is never returned).
    """
    if not isinstance(schedule, Schedule) or not schedule.ok:
        raise ProblemError("smooth() needs a schedule with speeds (schedule.ok)")
    model, name = _smoother(smoother, options)
    t0 = time.perf_counter()
    result = model.smooth(schedule)
    elapsed = time.perf_counter() - t0
    if result.schedule is not None:  # retimed between the zone boundaries (zone_spline)
        if result.schedule.problem is not schedule.problem or not result.schedule.ok:
            raise SolverError(f"the {name!r} smoother returned a schedule of another problem")
        schedule = result.schedule
    draft = Plan(
        schedule,
        result.trajectories,
        smoother=name,
        smooth_time_s=elapsed,
        continuous=result.continuous,
        smoother_timed_out=result.timed_out,
        smoother_info=result.info,
    )
    report = verify(schedule.problem, draft)
    if not report.ok:
        raise SolverError(
            f"the {name!r} smoother produced a plan that fails verification:\n"
            + report.summary(10)
        )
    status = schedule.status.value if report.limits_ok else PlanStatus.LIMITS_EXCEEDED
    return draft.with_(report=report, status=status)


def plan(
    problem: Problem,
    formulation="lp",
    smoother="spline",
    *,
    formulation_options: dict | None = None,
    smoother_options: dict | None = None,
    **solve_kwargs,
) -> Plan:
    """Both steps: ``solve`` then ``smooth``, verified.

    The defaults, ``lp`` (with its kinematic rows for vehicles that carry ``a_max``) and
    ``spline``, are meant to give plans within the vehicles' limits, and did on every
    warehouse scenario of ``python -m benchmarks.drivability --sweep`` for a_max (2 of 38
    exceed j_max; their status says so). The paper's own pipeline
    is ``plan(problem, "lp", "paper", formulation_options={"kinematic": False})``.

    ``formulation_options`` and ``smoother_options`` go to the two constructors;
    ``solve_kwargs`` (``warm_start``, ``order``, ``reference``, ``fallback``) to
    :func:`solve`.
    """
    schedule = solve(problem, formulation, **solve_kwargs, **(formulation_options or {}))
    return smooth(schedule, smoother, **(smoother_options or {}))
