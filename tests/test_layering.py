"""The layer rule of docs/design.md ("imports point downwards only"), read from every module.

Every ``.py`` under ``egrasp_drake/`` is parsed with :mod:`ast` and every import it
makes is collected: at module level and inside functions, methods and ``if`` blocks
alike (an import that runs only when a function is called is still a dependency, and
one put inside a function to dodge an import cycle is still the cycle).  From them:

* the graph of the package's modules must have no cycle;
* layer 1 (``egrasp_drake/estimation/``, and the top level ``egrasp_drake/__init__.py``
  and ``yaml_io.py`` that it serves) imports only numpy, scipy, open3d, PIL and the
  standard library; pydrake only where the design allows it (``frames.to_rigid_transform``,
  the one conversion to a Drake value, imported lazily); never torch, never
  ``systems``, ``methods`` or ``apps``;
* ``methods`` (the registry, the baselines, torch) imports estimation, never ``systems``
  or ``apps``;
* ``systems`` (pydrake) imports estimation and methods, never ``apps``.

And at run time: importing the estimator and estimating a grasp loads no pydrake.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "egrasp_drake"

#: third-party packages layer 1 may import (docs/design.md: numpy, scipy and open3d;
#: PIL reads mask images, yaml the gripper-spec files; numba, optional, compiles the
#: estimator's inner loops: estimation/kernels_numba.py)
LAYER1_THIRD_PARTY = {"numpy", "scipy", "open3d", "PIL", "yaml", "numba"}
#: (module, function) pairs of layer 1 allowed a lazy pydrake import: the conversion of
#: a 4x4 array to a RigidTransform, which loads pydrake only when a caller asks for one
LAYER1_PYDRAKE = {("egrasp_drake.estimation.frames", "to_rigid_transform")}

#: which of the package's layers each layer may import (its own always)
ALLOWED = {
    "estimation": {"estimation"},
    "methods": {"estimation", "methods"},
    "systems": {"estimation", "methods", "systems"},
    "apps": {"estimation", "methods", "systems", "apps", "data"},
    "data": {"estimation", "data"},
}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> str:
    """``estimation``, ``methods``, ``systems``, ``apps`` or ``data``; the top-level
    modules (``egrasp_drake``, ``egrasp_drake.yaml_io``) belong to layer 1."""
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in ALLOWED:
        return parts[1]
    return "estimation"


class _Imports(ast.NodeVisitor):
    """Every import of one module: (imported module, line, enclosing function or '')."""

    def __init__(self, module: str, is_package: bool):
        self.module, self.is_package = module, is_package
        self.found: list[tuple[str, int, str]] = []
        self.strings: list[tuple[str, int]] = []
        self._func: list[str] = []

    def _visit_function(self, node):
        self._func.append(node.name)
        self.generic_visit(node)
        self._func.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = _visit_function

    def _add(self, name: str, line: int):
        self.found.append((name, line, self._func[0] if self._func else ""))

    def visit_Import(self, node: ast.Import):
        for alias in node.names:
            self._add(alias.name, node.lineno)

    def visit_Constant(self, node: ast.Constant):
        # "egrasp_drake.x.y" or "egrasp_drake.x.y:attr": a module named for importlib
        if isinstance(node.value, str) and MODULE_STRING.fullmatch(node.value):
            if node.value.partition(":")[0] in MODULES:  # (not an entry-point group's name)
                self.strings.append((node.value.partition(":")[0], node.lineno))

    def visit_ImportFrom(self, node: ast.ImportFrom):
        if node.level:  # relative: resolve against this module's package
            base = self.module.split(".")
            if not self.is_package:
                base = base[:-1]
            base = base[: len(base) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        self._add(target, node.lineno)
        # `from egrasp_drake.x import y` may import the submodule x.y
        for alias in node.names:
            sub = f"{target}.{alias.name}"
            if sub in MODULES:
                self._add(sub, node.lineno)


def _files() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = _files()
MODULE_STRING = re.compile(r"egrasp_drake(\.\w+)+(:\w+)?")


def _imports():
    out, strings = {}, {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        v = _Imports(mod, path.name == "__init__.py")
        v.visit(tree)
        out[mod], strings[mod] = v.found, v.strings
    return out, strings


IMPORTS, MODULE_STRINGS = _imports()


def _internal(name: str) -> str | None:
    """The package module an import refers to (its longest known prefix), or None."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _where(mod: str, line: int) -> str:
    return f"{MODULES[mod].relative_to(PACKAGE.parent)}:{line}"


def test_reads_every_module():
    # the walk finds the modules of every layer, and the imports inside functions
    assert {layer(m) for m in MODULES} == set(ALLOWED)
    assert len(MODULES) == len(list(PACKAGE.rglob("*.py")))
    lazy = [(m, name) for m, found in IMPORTS.items() for name, _, f in found if f]
    assert ("egrasp_drake.estimation.frames", "pydrake.math") in lazy


def test_no_import_cycle():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    lines: dict[tuple[str, str], int] = {}
    for mod, found in IMPORTS.items():
        # (a module named in a string for importlib is an import too)
        for name, line, _ in found + [(n, ln, "") for n, ln in MODULE_STRINGS[mod]]:
            dep = _internal(name)
            if dep is None or dep == mod:
                continue
            # importing a.b.c runs a/__init__ and a/b/__init__ first: those are edges too
            # (but a package's __init__ is not a dependency of its own submodules)
            parts = dep.split(".")
            for k in range(1, len(parts) + 1):
                d = ".".join(parts[:k])
                if d in MODULES and d != mod and not mod.startswith(d + "."):
                    graph[mod].add(d)
                    lines.setdefault((mod, d), line)
    # depth-first search; a back edge closes a cycle
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    report = [
        " -> ".join(f"{a} ({_where(a, lines[(a, b)])})" for a, b in zip(c, c[1:], strict=False))
        + f" -> {c[-1]}"
        for c in cycles
    ]
    assert not cycles, "import cycles:\n" + "\n".join(report)


def test_layer_rule():
    bad = []
    for mod, found in IMPORTS.items():
        here = layer(mod)
        for name, line, func in found:
            top = name.split(".")[0]
            dep = _internal(name)
            if dep is not None:
                if layer(dep) not in ALLOWED[here]:
                    bad.append(f"{_where(mod, line)}: {here} imports {layer(dep)} ({name})")
                continue
            if here == "estimation":
                if top == "pydrake" and (mod, func) in LAYER1_PYDRAKE:
                    continue
                if top in LAYER1_THIRD_PARTY or top in sys.stdlib_module_names:
                    continue
                bad.append(f"{_where(mod, line)}: layer 1 imports {name}")
            elif here == "methods" and top == "pydrake":
                bad.append(f"{_where(mod, line)}: methods imports {name}")
        # a module named in a string is imported through importlib: the same dependency
        for name, line in MODULE_STRINGS[mod]:
            dep = _internal(name)
            if dep is not None and layer(dep) not in ALLOWED[here]:
                bad.append(f"{_where(mod, line)}: {here} names {layer(dep)} ({name!r}) to import")
    assert not bad, "imports against the layer rule (docs/design.md):\n" + "\n".join(bad)


def test_estimation_layer_does_not_import_pydrake():
    code = (
        "import sys, numpy as np\n"
        "import egrasp_drake\n"
        "from egrasp_drake.estimation import camera, cloud, noise, ellipsoid, grasp\n"
        "from egrasp_drake.estimation import gripper, synthetic\n"
        "from egrasp_drake import GraspEstimator\n"
        "from egrasp_drake.estimation.synthetic import ellipsoid_surface\n"
        "g = GraspEstimator().estimate(ellipsoid_surface([0.04, 0.02, 0.015], 500, 0).points)\n"
        "assert 'pydrake' not in sys.modules, 'layer 1 pulled in pydrake'\n"
        "g.X_WG\n"
        "assert 'pydrake' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
