"""The rooms' rules (docs/architecture.md), checked on the source by static analysis.

Every ``import`` statement of ``traffic_opt``, ``formulations`` and ``benchmarks`` is read
with :mod:`ast`, the lazy ones inside functions included, so that a rule cannot be dodged by
moving an import into a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("traffic_opt", "formulations", "benchmarks")
GENERATED = {"traffic_opt/smoothing/_freefix_generated.py"}
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _walk(tree):
    """Every node but those under ``if TYPE_CHECKING:`` (annotations only, never run)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))


def _imports(name: str):
    """``(target module, imported names, line)`` of every import in module ``name``."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    pkg = name if _is_package(name) else name.rpartition(".")[0]
    for node in _walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target, tuple(a.name for a in node.names), node.lineno


def _edges():
    """Module-level dependency edges ``(src, dst, line, name)`` between project modules.

    ``from pkg import sub`` counts as an edge to the submodule ``pkg.sub``, otherwise to
    ``pkg`` (its ``__init__``). The implicit import of parent packages is not an edge.
    """
    for src in MODULES:
        for target, names, line in _imports(src):
            if target.split(".")[0] not in PACKAGES:
                continue
            if names:
                for n in names:
                    sub = f"{target}.{n}"
                    if sub in MODULES:
                        yield src, sub, line, None
                    elif target in MODULES:
                        yield src, target, line, n
            elif target in MODULES:
                yield src, target, line, None


EDGES = list(_edges())


def test_no_import_cycle():
    g = nx.DiGraph()
    g.add_edges_from((s, d) for s, d, _, _ in EDGES if s != d)
    cycles = list(nx.simple_cycles(g, length_bound=6))
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c + [c[0]]) for c in cycles[:5])


def test_core_reaches_formulations_only_through_the_package():
    bad = [f"{s}:{line} imports {d}" for s, d, line, _ in EDGES
           if s.startswith("traffic_opt") and d.startswith("formulations.")]
    assert not bad, "\n".join(bad)


def test_no_private_name_imported_from_another_module():
    bad = []
    for s, d, line, name in EDGES:
        last = d.rpartition(".")[2]
        if name is not None and name.startswith("_") and not name.startswith("__"):
            bad.append(f"{s}:{line} imports {d}.{name}")
        elif name is None and last.startswith("_") and d != s and not last.startswith("__"):
            # a private module may be imported only by its own package
            if not s.startswith(d.rpartition(".")[0] + ".") and s != d.rpartition(".")[0]:
                bad.append(f"{s}:{line} imports the private module {d}")
    assert not bad, "\n".join(bad)


def test_tests_import_no_private_names():
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES:
                for a in node.names:
                    if f"{node.module}.{a.name}".replace(".", "/") + ".py" in GENERATED:
                        continue  # the regenerate-and-diff test reads the generated module
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {a.name}")
    assert not bad, "tests import private names:\n" + "\n".join(bad)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_source_file_over_the_limit(name):
    path = MODULES[name]
    rel = path.relative_to(ROOT).as_posix()
    if rel in GENERATED:
        return
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{rel} has {n} lines (at most {MAX_LINES})"


def test_no_shadowed_module():
    """``import traffic_opt.X as m`` must give the module, never a function bound over it."""
    import importlib

    import traffic_opt

    for name in MODULES:
        if not name.startswith("traffic_opt.") or name.count(".") != 1 or name.endswith("__main__"):
            continue
        attr = name.split(".")[1]
        mod = importlib.import_module(name)
        value = getattr(traffic_opt, attr, mod)
        assert value is mod, f"traffic_opt.{attr} is {value!r}, not the module {name}"


def test_docs_do_not_point_outside_the_repository():
    bad = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
                 *(MODULES[m] for m in MODULES)]:
        text = path.read_text(encoding="utf-8")
        if "../shared" in text or "shared/paper" in text or "shared/DESIGN" in text:
            bad.append(str(path.relative_to(ROOT)))
    assert not bad, "these point at ../shared, which a user's clone has not: " + ", ".join(bad)


# Layers of docs/architecture.md: a room imports only rooms of a lower layer.
LAYERS = {
    0: ("errors",),
    1: ("jsonio", "registry", "polynomials", "kinematics"),
    2: ("problem", "trajectory"),
    3: ("schedule", "precedence", "synthetic", "geometry", "smoothing"),
    4: ("plans", "plotting"),
    5: ("verification",),
    6: ("formulations",),
    7: ("api",),
    7.5: ("drivable",),  # uses the façade (api): plans within the limits by zone_spline
    8: ("tms", "testing"),
    9: ("sim",),
    9.5: ("vda5050",),  # between sim and cli: it uses tms/ and sim/, cli uses it
    10: ("cli", "codegen"),
    11: ("traffic_opt", "__main__"),
    12: ("benchmarks",),
}
RANK = {room: layer for layer, rooms in LAYERS.items() for room in rooms}


def _room(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "traffic_opt":
        return parts[1] if len(parts) > 1 else "traffic_opt"
    return parts[0]


def test_every_module_has_a_layer():
    missing = sorted({_room(m) for m in MODULES} - set(RANK))
    assert not missing, f"rooms missing from LAYERS (and docs/architecture.md): {missing}"


def test_rooms_import_only_lower_layers():
    bad = sorted({f"{s}:{line} ({_room(s)}, layer {RANK[_room(s)]}) imports {d} "
                  f"({_room(d)}, layer {RANK[_room(d)]})"
                  for s, d, line, _ in EDGES
                  if _room(s) != _room(d) and RANK[_room(s)] <= RANK[_room(d)]})
    assert not bad, "\n".join(bad)
