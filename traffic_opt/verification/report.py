"""The verifier's findings: :class:`Violation`, :class:`Report`, and its tolerances."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["CONT_TOL", "REL_TOL", "SPEED_TOL_MPS", "TIME_TOL_S", "Report", "Violation"]

TIME_TOL_S = 1e-9  # absolute slack on zone separations and kept segment times
REL_TOL = 1e-9  # relative slack on speed bounds and positions
SPEED_TOL_MPS = 1e-9  # v(t) ≥ −SPEED_TOL_MPS
CONT_TOL = 1e-7  # relative jump allowed at a knot (s, v, a)


@dataclass(frozen=True)
class Violation:
    """One failed check, in words and figures."""

    kind: str  # speed_bound, times, overlap, order, coverage, kept_time, negative_speed,
    #            rest_node, continuity, boundary, distance, limit_a, limit_j, format
    message: str
    vehicle: str | None = None
    segment: int | None = None
    conflict: int | None = None
    value: float = float("nan")
    limit: float = float("nan")

    def __str__(self) -> str:
        return self.message


_LIMIT_KINDS = ("limit_a", "limit_j")


@dataclass(frozen=True)
class Report:
    """The verifier's findings.

    Attributes
    ----------
    violations
        Every failed check (safety violations and limit exceedances).
    checks
        Names of the checks that were run.
    figures
        Measured figures: ``min_zone_gap_s``, ``min_speed_mps``, ``min_distance_m``,
        ``peak_abs_a_mps2`` / ``peak_abs_j_mps3`` per vehicle (infinite where a
        discontinuous plan's speed jumps), ``max_speed_jump_mps`` / ``max_accel_jump_mps2``
        per vehicle, ...
    """

    violations: tuple[Violation, ...] = ()
    checks: tuple[str, ...] = ()
    figures: dict = field(default_factory=dict)

    @property
    def safety_violations(self) -> tuple[Violation, ...]:
        return tuple(v for v in self.violations if v.kind not in _LIMIT_KINDS)

    @property
    def limit_violations(self) -> tuple[Violation, ...]:
        return tuple(v for v in self.violations if v.kind in _LIMIT_KINDS)

    @property
    def ok(self) -> bool:
        """No safety violation (limit exceedances are reported separately)."""
        return not self.safety_violations

    @property
    def limits_ok(self) -> bool:
        return not self.limit_violations

    def __bool__(self) -> bool:
        return self.ok

    def __repr__(self) -> str:
        # one line, however many findings (the dataclass default printed every figure)
        head = "valid" if self.ok else f"{len(self.safety_violations)} violation(s)"
        return (f"Report({head}, {len(self.limit_violations)} limit exceedance(s), "
                f"{len(self.checks)} checks)")

    def summary(self, max_lines: int = 20, *, limits: bool = True) -> str:
        """Human-readable findings; ``limits=False`` leaves out the limit exceedances."""
        shown = self.violations if limits else self.safety_violations
        if not shown:
            text = f"valid ({len(self.checks)} checks: {', '.join(self.checks)})"
            if not limits and not self.limits_ok:
                text += f"; {len(self.limit_violations)} limit exceedance(s)"
            return text
        lines = [f"{len(shown)} violation(s):"]
        lines += [f"  - {v.message}" for v in shown[:max_lines]]
        if len(shown) > max_lines:
            lines.append(f"  ... and {len(shown) - max_lines} more")
        return "\n".join(lines)
