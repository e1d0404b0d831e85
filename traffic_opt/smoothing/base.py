"""The Step-2 smoother interface."""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:
    from ..schedule import Schedule
    from .trajectory import Trajectory

__all__ = ["Smoother"]


class Smoother:
    """Base class of Step-2 smoothers: a Schedule in, one :class:`Trajectory` per vehicle out.

    Subclasses take only keyword parameters with defaults, and their ``__init__`` only
    stores them (scikit-learn style), so that a smoother is cheap to build, printable and
    copyable with :meth:`get_params`. All work happens in :meth:`trajectories`.

    Attributes
    ----------
    name
        The registry name.
    continuous
        Whether s, v and a are continuous along the produced trajectories.
    """

    name: ClassVar[str] = ""
    continuous: ClassVar[bool] = True

    def trajectories(self, schedule: Schedule) -> tuple[Trajectory, ...]:
        """One trajectory per vehicle, in the problem's vehicle order.

        Every segment entry time ``τ_k`` of the schedule is a knot of the vehicle's
        trajectory, and ``s(τ_k)`` is the arc length at the segment start.
        """
        raise NotImplementedError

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
