"""The Step-2 smoother interface and its result type."""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from ..schedule import Schedule
    from ..trajectory import Trajectory

__all__ = ["Smoother", "SmootherResult"]


@dataclass(frozen=True, eq=False)
class SmootherResult:
    """What one :meth:`Smoother.smooth` call produced.

    Attributes
    ----------
    trajectories
        One trajectory per vehicle, in the problem's vehicle order.
    info
        The smoother's own diagnostics (``None`` if it has none): for ``spline`` a
        ``tuple[SplineInfo, ...]``, one per vehicle; for ``paper`` a dict
        (``three_phase_segments``, ``three_phase_ok``, ``min_speed_mps``, ...).
    timed_out
        Whether the smoother stopped at its time budget (the trajectories are then as safe,
        possibly less smooth).
    continuous
        Whether s, v and a are continuous along the trajectories (the verifier then checks
        the jumps at the knots and the boundary states).
    schedule
        ``None``: the trajectories keep every segment entry time of the input schedule.
        Otherwise the schedule whose entry times they keep instead (``zone_spline``
        retimes the boundaries that start or end no zone occupancy): the plan is built and
        verified on it.
    """

    trajectories: tuple[Trajectory, ...]
    info: Any = None
    timed_out: bool = False
    continuous: bool = True
    schedule: Schedule | None = None

    def __post_init__(self):
        object.__setattr__(self, "trajectories", tuple(self.trajectories))

    def __repr__(self) -> str:
        # one line (the dataclass default printed every trajectory and every info entry)
        info = "None" if self.info is None else type(self.info).__name__
        return (f"SmootherResult({len(self.trajectories)} trajectories, continuous="
                f"{self.continuous}, timed_out={self.timed_out}, info: {info})")


class Smoother:
    """Base class of Step-2 smoothers: a Schedule in, one :class:`Trajectory` per vehicle out.

    Subclasses take only keyword parameters with defaults, and their ``__init__`` only
    stores them (scikit-learn style), so that a smoother is cheap to build, printable and
    copyable with :meth:`get_params`. All work happens in :meth:`smooth`, which keeps no
    state on the instance: everything a call found is in its :class:`SmootherResult`.

    A subclass implements :meth:`smooth`; one that implements only :meth:`trajectories`
    (the interface before :class:`SmootherResult`) still works, with no info.

    Attributes
    ----------
    name
        The registry name.
    continuous
        Whether s, v and a are continuous along the produced trajectories.
    """

    name: ClassVar[str] = ""
    continuous: ClassVar[bool] = True

    def smooth(self, schedule: Schedule) -> SmootherResult:
        """One trajectory per vehicle, in the problem's vehicle order, with diagnostics.

        Every segment entry time ``τ_k`` of the schedule is a knot of the vehicle's
        trajectory, and ``s(τ_k)`` is the arc length at the segment start (or, when the
        result carries a retimed ``schedule``, at that schedule's entry times).
        """
        if type(self).trajectories is Smoother.trajectories:
            raise NotImplementedError(
                f"{type(self).__name__} implements neither smooth() nor trajectories()"
            )
        return SmootherResult(self.trajectories(schedule), continuous=self.continuous)

    def trajectories(self, schedule: Schedule) -> tuple[Trajectory, ...]:
        """``smooth(schedule).trajectories``: the trajectories alone."""
        return self.smooth(schedule).trajectories

    def get_params(self) -> dict:
        """The constructor parameters and their current values."""
        sig = inspect.signature(type(self).__init__)
        return {
            p: getattr(self, p)
            for p in sig.parameters
            if p != "self" and sig.parameters[p].kind is inspect.Parameter.KEYWORD_ONLY
        }

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"
