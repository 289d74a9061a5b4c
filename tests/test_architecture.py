"""The import layering the README states is the one the code has (every import, lazy ones too).

Layers, lowest first (a module may import its own layer and the layers below, never above)::

    base (errors, units, _validate, _io, _progress, _cache, _pool, _interrupt, defaults, registry)
    -> geometry (materials, geometry, outline, catalog)
    -> stiffness -> symbolic -> models
    -> design / sim / stability / drive / optimal
    -> report -> run (run, pipeline, sweep, config) -> cli

Measured on the code before this test existed: models import symbolic (not the other way round,
as the README said), and the data objects of design/sim/stiffness/outline import their plotting
functions lazily from ``gearctl.report.plot_*`` in ``.plot()`` methods. That last pattern is
allowed by rule (CONVENTIONS.md, "data objects only delegate": scikit-fem's ``Mesh.draw``); any
other upward import must be in :data:`EXCEPTIONS` with its reason, and an exception that no longer
occurs fails the test so the list cannot rot.
"""

from __future__ import annotations

import ast
import functools
import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gearctl"

#: Layer of every top-level part of the package (rank: lower is more basic).
LAYERS: dict[str, int] = {
    **dict.fromkeys(("errors", "units", "_validate", "_io", "_progress", "_cache", "_pool",
                     "_interrupt", "defaults"), 0),
    # the registries import only gearctl.errors (their factories are "module:function" strings),
    # so every layer may read them -- stiffness.MODELS and sim.controllers.CONTROLLERS are views
    # of them (issue 14.1: one source per extension point); test_registry_is_a_base_module
    "registry": 0,
    **dict.fromkeys(("materials", "geometry", "outline", "catalog", "data"), 1),
    "stiffness": 2,
    "symbolic": 3,
    "models": 4,
    **dict.fromkeys(("design", "sim", "stability", "drive", "optimal"), 5),
    "report": 6,
    **dict.fromkeys(("run", "pipeline", "sweep", "config", "examples"), 7),
    **dict.fromkeys(("cli", "__main__"), 8),
}

#: The README's sentence, as the layers above read in order.
README_ORDER = ("geometry -> stiffness -> symbolic -> models -> design/sim/stability/drive/optimal -> report "
                "-> run -> cli")

#: Upward imports allowed by name: (importing module, imported module) -> reason.
EXCEPTIONS: dict[tuple[str, str], str] = {
    ("gearctl.design.report", "gearctl.report.tune_report"): (
        "design.report.write_tune_report keeps its public place in gearctl.design and delegates "
        "(a lazy import) to the tune report, which is built in the report layer"),
}


#: Known import cycles inside one package (lazy imports), with their reason. A new cycle fails the
#: test; a listed one that has gone only warns (the modules belong to other owners).
KNOWN_CYCLES: dict[frozenset[str], str] = {
    frozenset({"gearctl.sim.closed_loop", "gearctl.sim.integrate"}): (
        "ClosedLoop's evaluate helpers call the compiled integrator's mapped evaluation lazily; "
        "integrate builds on closed_loop's blocks"),
    frozenset({"gearctl.run.stages", "gearctl.run.verdict"}): (
        "the stability stage (in stages) reads the verdict matrix's damping ratios lazily from verdict, "
        "which builds on stages' task runner (moving DAMPING_RATIOS into stages would break it)"),
    frozenset({"gearctl.stiffness.fe", "gearctl.stiffness.fe_data"}): (
        "fe reads the shipped FE records lazily; fe_data stamps them with fe.FE_VERSION (regeneration)"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int, bool, str]]:
    """(imported module, line, lazy?, enclosing function name) of every gearctl import in ``path``."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []

    def visit(node: ast.AST, func: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for sub in child.orelse:  # annotations only: not an import at run time
                    visit(ast.Module(body=[sub], type_ignores=[]), func)
                continue
            here = func
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                here = child.name
            if isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == "gearctl":
                        out.append((alias.name, child.lineno, bool(func), func))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                if mod.split(".")[0] == "gearctl":
                    if mod == "gearctl":  # from gearctl import X: X may be a subpackage
                        for alias in child.names:
                            target = f"gearctl.{alias.name}" if alias.name != "__version__" else "gearctl"
                            out.append((target, child.lineno, bool(func), func))
                    else:
                        out.append((mod, child.lineno, bool(func), func))
            visit(child, here)

    visit(tree, "")
    return out


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


@functools.lru_cache(maxsize=1)
def _all_imports() -> dict[str, list[tuple[str, int, bool, str]]]:
    return {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def _is_plot_delegate(target: str, lazy: bool) -> bool:
    """A data object's ``.plot()`` importing its drawing function from the report layer (or from
    its own package's drawing module, e.g. ``gearctl.stability.plot``)."""
    return lazy and re.fullmatch(r"gearctl\.(report\.plot_\w+|\w+\.plot(_\w+)?)", target) is not None


def test_every_part_of_the_package_has_a_layer():
    parts = {_part(m) for m in _all_imports()} - {""}
    assert parts <= set(LAYERS), f"give these a layer in LAYERS: {sorted(parts - set(LAYERS))}"


def test_readme_states_the_layering_checked_here():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert README_ORDER in " ".join(text.split()), "README.md must state: " + README_ORDER
    # README_ORDER is LAYERS read in order (the named layers only)
    named = [s.split("/") for s in README_ORDER.split(" -> ")]
    ranks = [{LAYERS[n] for n in group} for group in named]
    assert all(len(r) == 1 for r in ranks) and [r.pop() for r in ranks] == sorted(
        {LAYERS[g[0]] for g in named})


def test_no_import_points_upwards():
    found: set[tuple[str, str]] = set()
    bad = []
    for module, imports in _all_imports().items():
        src = LAYERS.get(_part(module), 7 if module == "gearctl" else None)
        if module == "gearctl":  # the package's public API re-exports from every layer
            continue
        for target, line, lazy, _func in imports:
            if target == "gearctl":  # only ``from gearctl import __version__`` maps here
                continue
            dst = LAYERS.get(_part(target))
            if dst is None or dst <= src:
                continue
            if _is_plot_delegate(target, lazy):
                continue
            if (module, target) in EXCEPTIONS and lazy:
                found.add((module, target))
                continue
            bad.append(f"{module}:{line} imports {target} ({'lazy' if lazy else 'module level'}); "
                       f"layer {_part(module)} ({src}) < {_part(target)} ({dst})")
    assert not bad, "upward imports:\n" + "\n".join(bad)
    stale = set(EXCEPTIONS) - found
    assert not stale, f"listed exceptions that no longer occur (remove them): {sorted(stale)}"


def test_plot_delegates_only_delegate():
    """Where a lower layer reaches up into report.plot_*, it is a lazy import inside a method
    whose name says it draws (plot*, save_*figures, draw*) -- never at module level."""
    bad = []
    for module, imports in _all_imports().items():
        if LAYERS.get(_part(module), 9) >= LAYERS["report"] or module == "gearctl":
            continue
        for target, line, lazy, func in imports:
            if target.startswith("gearctl.report.plot_") and not (
                    lazy and re.match(r"(plot|save_\w*figures|draw)", func)):
                bad.append(f"{module}:{line} {target} in {func or 'module level'}")
    assert not bad, bad


def _graph(include_delegates: bool) -> dict[str, set[str]]:
    mods = _all_imports()
    g: dict[str, set[str]] = defaultdict(set)
    for module, imports in mods.items():
        for target, _line, lazy, _func in imports:
            if module == "gearctl" or target == "gearctl":
                continue
            if not include_delegates and (_is_plot_delegate(target, lazy) or (module, target) in EXCEPTIONS):
                continue
            # an import of a package means its __init__
            if target in mods and target != module:
                g[module].add(target)
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    import sys

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10000))
    try:
        for v in list(g):
            if v not in index:
                strong(v)
    finally:
        sys.setrecursionlimit(limit)
    return out


def test_no_import_cycles_between_modules():
    """No two modules import each other, directly or through others (lazy imports count);
    package ``__init__`` re-exports and the plot delegates are left out; known cycles listed."""
    import warnings

    g = _graph(include_delegates=False)
    # a package __init__ importing its own modules is a re-export, not a dependency of the package
    for mod in list(g):
        g[mod] = {t for t in g[mod] if not (mod.startswith(t + ".") or t.startswith(mod + "."))}
    cycles = [frozenset(c) for c in _cycles(g)]
    new = [sorted(c) for c in cycles if c not in KNOWN_CYCLES]
    assert not new, f"import cycles (break them, or list them in KNOWN_CYCLES with a reason): {new}"
    gone = [sorted(c) for c in KNOWN_CYCLES if c not in cycles]
    if gone:
        warnings.warn(f"KNOWN_CYCLES lists cycles that are gone (remove them): {gone}", stacklevel=1)


@pytest.mark.parametrize("pair", sorted(EXCEPTIONS))
def test_exceptions_are_lazy_imports(pair):
    module, target = pair
    path = ROOT / (module.replace(".", "/") + ".py")
    hits = [i for i in _imports(path) if i[0] == target]
    assert hits and all(lazy for _, _, lazy, _ in hits)


def test_registry_is_a_base_module():
    """gearctl.registry imports nothing of gearctl but errors, not even lazily (what lets the base
    layer hold it); a factory that needs the upper layers is a 'module:function' string."""
    imports = {target for target, *_ in _imports(PACKAGE / "registry.py")}
    assert imports <= {"gearctl.errors"}, sorted(imports)
