"""The hand-solved catalogue: small problems whose optima are derived by hand.

Every vehicle drives 1 m segments (``v_max`` 1 m/s unless said otherwise), so at full speed a
segment takes 1 s and the times below can be read off the segment indices. A :class:`Case`
records the optimum over all crossing orders and, per crossing order that matters, the
optimum of the LP for that order: the precedence heuristic's order and the optimal one. The
derivation of each number is in the comment of its factory. Three larger grids of crossing
lanes have no hand optimum; the exact MILP is their yardstick. Two cases admit no schedule
in any order.

Orders are written as the id of the first vehicle of every conflict, in conflict order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from traffic_opt.problem import Conflict, Problem, Vehicle
from traffic_opt.synthetic import crossing_lanes

__all__ = [
    "CATALOGUE",
    "Case",
    "both_inside",
    "cannot_wait",
    "chain",
    "crossing",
    "free_roads",
    "gate",
    "head_on",
    "in_zone",
    "returning",
    "unit_vehicle",
]


def unit_vehicle(vid: str, n: int, release: float = 0.0, v_max: float = 1.0,
                 v_min: float = 0.1) -> Vehicle:
    """A vehicle with ``n`` segments of 1 m, one speed range on all of them."""
    return Vehicle(vid, [1.0] * n, [v_min] * n, [v_max] * n, release_time_s=release)


def crossing(clearance: float = 0.0) -> Problem:
    """Two vehicles through one one-segment zone at the same time.

    Both reach their zone (segment 2 of 4) at 2 s at full speed and would share it during
    [2, 3] s: one waits until the other leaves at 3 s (plus the clearance). Travel 4 and
    5 s (+ clearance), mean 4.5 s, in either order; the heuristic breaks the tie for the
    first-listed vehicle, ``a``.
    """
    return Problem(
        (unit_vehicle("a", 4), unit_vehicle("b", 4)),
        (Conflict(("a", "b"), ((2, 2), (2, 2))),),
        clearance_time_s=clearance,
    )


def in_zone() -> Problem:
    """A vehicle standing inside the zone must cross first.

    a stands inside the zone (its range starts at segment 0) until its release at 5 s and
    occupies it during [5, 7] s; b would pass during [1, 2] s, but a must go first, so b
    enters segment 1 at 7 s: travel 4 s (a) and 9 s (b), mean 6.5 s, although b first would
    give 3.5 s.
    """
    return Problem(
        (unit_vehicle("a", 4, release=5.0), unit_vehicle("b", 3)),
        (Conflict(("a", "b"), ((0, 1), (1, 1))),),
    )


def chain() -> Problem:
    """The heuristic's transitive order costs more than the optimal one.

    Zone 0: a [1, 2] s before b [2, 3] s; zone 1: b [3, 4] s before c [4, 5] s (neither
    waits), so the heuristic's graph implies a before c in zone 2, where a occupies
    [5, 7] s and c [5, 6] s: c waits 2 s, travel 8, 8, 10 s, mean 26/3 s. The optimum lets c
    go first and a wait 1 s (on segments 2-4, after zone 0): travel 9, 8, 8 s, mean 25/3 s
    (zone 2 needs a delay of ≥ 1 s on a or ≥ 2 s on c; zones 0 and 1 need none).
    """
    return Problem(
        (unit_vehicle("a", 8), unit_vehicle("b", 8), unit_vehicle("c", 8)),
        (
            Conflict(("a", "b"), ((1, 1), (2, 2))),
            Conflict(("b", "c"), ((3, 3), (4, 4))),
            Conflict(("a", "c"), ((5, 6), (5, 5))),
        ),
    )


def gate() -> Problem:
    """Three vehicles through one place at once: one zone of three occupancies.

    All three reach the zone (segment 2 of 4) at 2 s at full speed. They pass one after the
    other: [2, 3], [3, 4] and [4, 5] s, travel 4, 5 and 6 s, mean 5 s in any of the six
    sequences. The zone has three pairwise conflicts, (a, b), (a, c), (b, c); the heuristic
    breaks the ties by vehicle: a, b, c, i.e. firsts ``("a", "a", "b")``.
    """
    return Problem(
        (unit_vehicle("a", 4), unit_vehicle("b", 4), unit_vehicle("c", 4)),
        (Conflict(("a", "b", "c"), ((2, 2), (2, 2), (2, 2))),),
    )


def returning() -> Problem:
    """A vehicle that passes one place twice, and another that fits in between.

    a (7 segments) is in the zone at its segments 1 and 5, during [1, 2] and [5, 6] s at
    full speed; b (5 segments) at its segment 3, during [3, 4] s: nobody waits, travel 7
    and 5 s, mean 6 s, with a first in the pair (a's first visit, b) and b first in the
    pair (b, a's second visit). The heuristic's graph, a before b from the first pair,
    puts b after a's second visit too: b enters at 6 s, travel 8 s, mean 7.5 s.
    """
    return Problem(
        (unit_vehicle("a", 7), unit_vehicle("b", 5)),
        (Conflict(("a", "b", "a"), ((1, 1), (3, 3), (5, 5))),),
    )


def head_on() -> Problem:
    """One corridor driven both ways.

    a's segments 2..7 are b's segments 2..7 of the reversed path (a's k is b's 9 − k). Both
    occupy the corridor during [2, 8] s at full speed: one waits 6 s, travel 10 and 16 s,
    mean 13 s, in either order (the heuristic picks ``a``).
    """
    return Problem(
        (unit_vehicle("a", 10), unit_vehicle("b", 10)),
        (Conflict(("a", "b"), ((2, 7), (2, 7))),),
    )


def free_roads() -> Problem:
    """No conflicts: everybody drives at full speed, 3 s (a) and 5 / 0.5 = 10 s (b)."""
    return Problem((unit_vehicle("a", 3), unit_vehicle("b", 5, v_max=0.5)))


def cannot_wait() -> Problem:
    """Infeasible in every order: neither vehicle can slow down enough to let the other by.

    As :func:`crossing`, but no segment may be driven slower than 0.9 m/s. Whoever crosses
    first leaves the zone (the end of segment 2) at 3 s at the earliest; the other enters it
    after its first two segments, at 2 / 0.9 ≈ 2.22 s at the latest: they overlap whatever
    the order.
    """
    return Problem(
        (unit_vehicle("a", 4, v_min=0.9), unit_vehicle("b", 4, v_min=0.9)),
        (Conflict(("a", "b"), ((2, 2), (2, 2))),),
    )


def both_inside() -> Problem:
    """Infeasible: two vehicles stand inside the same zone at the start (both must go first)."""
    return Problem(
        (unit_vehicle("a", 4), unit_vehicle("b", 4)),
        (Conflict(("a", "b"), ((0, 1), (0, 2))),),
    )


@dataclass(frozen=True)
class Case:
    """One problem of the catalogue and what is known about it.

    Parameters
    ----------
    name
        Short name, used in failure messages.
    make
        Builds the problem (a fresh one per call).
    optimum
        Mean travel time (s) of the best schedule over all crossing orders; ``None`` when
        not derived by hand (the MILP is then the yardstick) or when infeasible.
    orders
        Hand-derived LP optima per crossing order: ``{(first id per conflict, ...): mean
        travel time}``, for the orders that matter (the heuristic's and the optimal ones).
    heuristic
        The precedence heuristic's order (a key of ``orders``), or ``None``.
    first
        ``{conflict index: vehicle id}`` that must cross first whatever the formulation
        (it stands inside the zone at the start).
    infeasible
        No schedule exists, in any order.
    any_objective
        Full speed is optimal for any sensible objective, not only the mean travel time (no
        conflicts, one speed cap per vehicle): every formulation must reach ``optimum``.
    """

    name: str
    make: Callable[[], Problem]
    optimum: float | None = None
    orders: dict[tuple[str, ...], float] = field(default_factory=dict)
    heuristic: tuple[str, ...] | None = None
    first: dict[int, str] = field(default_factory=dict)
    infeasible: bool = False
    any_objective: bool = False

    @property
    def heuristic_optimum(self) -> float | None:
        """The optimum of the LP for the heuristic's order, if known."""
        return None if self.heuristic is None else self.orders[self.heuristic]


def _lanes(n: int, segments: int, spread: float, seed: int) -> Callable[[], Problem]:
    def make() -> Problem:
        return crossing_lanes(n, n_segments=segments, release_spread_s=spread, seed=seed)

    make.__name__ = f"lanes{n}"
    return make


CATALOGUE: dict[str, Case] = {
    case.name: case
    for case in (
        Case("crossing", crossing, (4 + 5) / 2, {("a",): 4.5, ("b",): 4.5}, ("a",)),
        Case("crossing_clearance", lambda: crossing(0.5), (4 + 5.5) / 2,
             {("a",): 4.75, ("b",): 4.75}, ("a",)),
        Case("in_zone", in_zone, (4 + 9) / 2, {("a",): 6.5}, ("a",), first={0: "a"}),
        Case("chain", chain, 25 / 3, {("a", "b", "a"): 26 / 3, ("a", "b", "c"): 25 / 3},
             ("a", "b", "a")),
        Case("head_on", head_on, (10 + 16) / 2, {("a",): 13.0, ("b",): 13.0}, ("a",)),
        Case("gate", gate, 5.0, {("a", "a", "b"): 5.0, ("a", "c", "c"): 5.0},
             ("a", "a", "b")),
        Case("returning", returning, 6.0, {("a", "b"): 6.0, ("a", "a"): 7.5}, ("a", "a")),
        Case("free_roads", free_roads, (3 + 10) / 2, {(): 6.5}, (), any_objective=True),
        Case("lanes4", _lanes(4, 12, 2.0, 1)),
        Case("lanes6", _lanes(6, 14, 3.0, 2)),
        Case("lanes8", _lanes(8, 24, 4.0, 3)),
        Case("cannot_wait", cannot_wait, infeasible=True),
        Case("both_inside", both_inside, infeasible=True),
    )
}
