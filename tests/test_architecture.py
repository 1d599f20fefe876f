"""Architecture: no import cycle inside the package (module-level and lazy imports alike),
and the reference INS does not import the linear model it verifies."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "tolsynth"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """module → the package modules it imports anywhere in its source (AST: top level,
    inside functions, under TYPE_CHECKING)."""
    mods = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        base = mod.split(".") if is_pkg else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    root = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                    prefix = ".".join(root + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                # `from . import x` imports the module x; `from .m import f` imports m
                targets = ([prefix] if node.module else []) + [f"{prefix}.{a.name}"
                                                               for a in node.names]
            for t in targets:
                if t in mods and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    out, state, stack = [], {}, []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                out.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return out


def test_no_import_cycles() -> None:
    cycles = _cycles(import_graph())
    assert not cycles, "import cycles: " + "; ".join(" → ".join(c) for c in cycles)


def test_reference_ins_does_not_import_the_linear_model() -> None:
    graph = import_graph()
    seen, todo = set(), ["tolsynth.sim.ins"]
    while todo:
        n = todo.pop()
        for m in graph.get(n, ()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    linear = {"tolsynth.core.maps", "tolsynth.core.errorequations", "tolsynth.core.transitions",
              "tolsynth.core.maprecursion", "tolsynth.core.initialstate",
              "tolsynth.core.mapoutputs", "tolsynth.synth.linearity"}
    assert not linear & seen, sorted(linear & seen)


def test_graph_sees_lazy_imports() -> None:
    """The checker itself: a function-level import counts (pipeline imports linearity
    lazily)."""
    assert "tolsynth.synth.linearity" in import_graph()["tolsynth.app.pipeline"]


#: Layers, lowest first: a module imports only from its own layer or below.
LAYER_ORDER = ("base", "core", "io", "sim", "synth", "compute", "viz", "app")
#: The one sanctioned upward edge: results' ``.plot()`` dispatches lazily to the plotting
#: module (python-control style: computation and plotting apart, results carry ``.plot()``).
UPWARD_ALLOWED = {("tolsynth.synth.results", "tolsynth.viz.plots"),
                  ("tolsynth.synth.results", "tolsynth.viz")}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 else "base"


def test_layers_import_only_downwards() -> None:
    bad = []
    for mod, deps in import_graph().items():
        if mod in ("tolsynth", "tolsynth.__main__"):
            continue                      # the package re-exports its public API
        for dep in deps:
            if dep == "tolsynth" or (mod, dep) in UPWARD_ALLOWED:
                continue
            if LAYER_ORDER.index(_layer(dep)) > LAYER_ORDER.index(_layer(mod)):
                bad.append(f"{mod} → {dep}")
    assert not bad, "upward imports: " + "; ".join(sorted(bad))


def _public_api() -> list[tuple[str, ast.AST]]:
    """Every public module-level function and class, and every public method of a public
    class, in the package (names without a leading underscore)."""
    out = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if not isinstance(node, ast.FunctionDef | ast.ClassDef) or node.name.startswith("_"):
                continue
            out.append((f"{rel}:{node.name}", node))
            if isinstance(node, ast.ClassDef):
                out += [(f"{rel}:{node.name}.{m.name}", m) for m in node.body
                        if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")]
    return out


def test_public_api_documented_and_typed() -> None:
    """The public API carries a docstring, and every public function its type annotations
    (parameters and return), so `help()` and a type checker tell a user what it takes."""
    undocumented, untyped = [], []
    for name, node in _public_api():
        if not ast.get_docstring(node):
            undocumented.append(name)
        if isinstance(node, ast.FunctionDef):
            args = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
            if (node.returns is None
                    or any(a.annotation is None for a in args if a.arg not in ("self", "cls"))):
                untyped.append(name)
    assert not undocumented, "public API without a docstring: " + ", ".join(undocumented)
    assert not untyped, "public functions without type annotations: " + ", ".join(untyped)


#: Modules still over the size limits, with the size they may not grow beyond (each to be
#: split; a new module or function gets no allowance).
MODULE_LINES_ALLOWED: dict[str, int] = {}
FUNCTION_LINES_ALLOWED: dict[tuple[str, str], int] = {}
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def test_modules_and_functions_fit_on_screens() -> None:
    """Every module ≤ 600 lines and every function ≤ 80 lines (one concept per module, a
    function on a screen), but for the listed ones, which may only shrink."""
    root = Path(__file__).resolve().parents[1]
    too_long = []
    for path in sorted((root / "tolsynth").rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        text = path.read_text(encoding="utf-8")
        n = text.count("\n") + (not text.endswith("\n"))
        if n > MODULE_LINES_ALLOWED.get(rel, MAX_MODULE_LINES):
            too_long.append(f"{rel}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > FUNCTION_LINES_ALLOWED.get((rel, node.name), MAX_FUNCTION_LINES):
                    too_long.append(f"{rel}:{node.lineno} {node.name}: {length} lines")
    assert not too_long, "\n".join(too_long)
