"""What a layout importer kept, dropped and warned about.

Importers (:mod:`.opentcs`, :mod:`.lif`) never silently discard what they cannot represent:
every dropped item is counted by kind (envelopes, locked paths, reverse travel, actions,
...) with its names, and every doubt about the original (a declared length that disagrees
with the geometry, a schema error) is a warning. :meth:`ImportReport.summary` is the text the
command line prints.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

__all__ = ["ImportReport", "LayoutWarning", "shipped_layout"]


def shipped_layout(name: str = "Demo-01.xml") -> Path:
    """The path of a layout shipped with the package (``"Demo-01.xml"``: openTCS's demo
    plant model, CC-BY-4.0, see ``traffic_opt/geometry/layouts/README.md``)."""
    path = Path(str(files("traffic_opt.geometry") / "layouts" / name))
    if not path.is_file() or path.suffix.lower() not in (".xml", ".json"):
        shipped = sorted(p.name for p in path.parent.glob("*.xml"))
        raise FileNotFoundError(f"no shipped layout {name!r} (shipped: {shipped})")
    return path


class LayoutWarning(UserWarning):
    """A doubt about an imported layout (the layout was imported anyway)."""


@dataclass(frozen=True)
class ImportReport:
    """The outcome of importing a layout.

    Attributes
    ----------
    source
        The file (or a description of the document) imported.
    format
        ``"opentcs"`` or ``"lif"``.
    counts
        What was imported, by kind (``nodes``, ``lanes``, ``locations``, ``blocks``).
    kinks
        The number of stop-and-turn joints (see :meth:`Roadmap.kinks
        <traffic_opt.geometry.Roadmap.kinks>`).
    kink_tolerance_rad
        The heading jump above which a joint counts as a kink.
    dropped
        Kind of item → the names (or JSON/XML paths) of the items not imported.
    warnings
        Doubts about the original, one sentence each, naming the element.
    declared_length_m
        Lane id → the length the layout declares (openTCS's routing cost), if any.
    """

    source: str
    format: str
    counts: Mapping[str, int]
    kinks: int
    kink_tolerance_rad: float
    dropped: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    declared_length_m: Mapping[str, float] = field(default_factory=dict, repr=False)

    def summary(self) -> str:
        """A few lines for people: counts, kinks, dropped items by kind, warnings."""
        lines = [
            f"{self.source} ({self.format}): "
            + ", ".join(f"{v} {k}" for k, v in self.counts.items())
            + f", {self.kinks} kinks (heading jumps > {self.kink_tolerance_rad:.3g} rad)"
        ]
        for kind, names in self.dropped.items():
            shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
            lines.append(f"dropped {len(names)} {kind}: {shown}")
        lines.append(f"{len(self.warnings)} warnings")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def emit(self) -> None:
        """Issue every warning as a :class:`LayoutWarning`."""
        for w in self.warnings:
            warnings.warn(w, LayoutWarning, stacklevel=3)
