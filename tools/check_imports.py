"""Fail on an import that breaks handprior's one-way data flow (docs/architecture.md).

Two checks over ``src/handprior``:

1. **Static**: every ``import`` / ``from … import`` in every module (including imports inside functions) is
   compared with the rules below, per part (a sub-package or a top-level module).
2. **Run time**: for each part, a fresh interpreter imports every module of the part and reports any forbidden
   part — or forbidden third-party package — that ended up in ``sys.modules``. This catches what no single
   import statement shows: imports made by package ``__init__`` files on the way (``import handprior.metrics``
   runs ``handprior/__init__.py`` first) and by the modules a permitted import pulls in.

    python tools/check_imports.py [--src src] [--static-only]

Exit 0 when clean; 1 with one line per violation (file, line, part, forbidden import) otherwise.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "handprior"

FOUNDATION = ("errors", "vocabulary", "fileio", "threads", "memory", "menagerie", "embodiment", "numerics")
"""Bottom-of-the-graph modules; every part may import them (they import only each other, see below)."""

MAY_IMPORT: dict[str, tuple[str, ...]] = {
    "__init__": (),
    "errors": (),
    "vocabulary": (),
    "fileio": ("errors",),
    "threads": (),
    "memory": (),
    "menagerie": ("errors",),
    "embodiment": ("errors", "vocabulary", "menagerie"),
    "numerics": ("errors",),
    "metrics": FOUNDATION,
    "interventions": (*FOUNDATION, "poses"),
    "policies": FOUNDATION,
    "sim": FOUNDATION,
    "poses": (*FOUNDATION, "sim", "data"),
    "sensitivity": (*FOUNDATION, "sim", "poses", "interventions", "policies", "metrics"),
    "data": (*FOUNDATION, "sim"),
    "training": (*FOUNDATION, "data", "policies"),
    "evaluation": (*FOUNDATION, "sim", "policies", "interventions", "data"),
    "designs": (*FOUNDATION, "sim", "data", "poses", "evaluation"),
    "rollout_video": (*FOUNDATION, "evaluation", "data", "metrics"),
    "sources": (*FOUNDATION, "evaluation", "data", "metrics"),
    "report": (*FOUNDATION, "sources", "evaluation", "metrics"),
    "demo": ("*",),
    "demo_steps": ("*",),
    "cli": ("*",),
    "__main__": ("cli",),
}
"""Part → the parts it may import (besides itself and the package root, whose ``__init__`` imports nothing).
``evaluation`` here means the rollout store's reader for ``sources`` and ``report``; at run time they are also
checked for never loading the simulator."""

NEVER_LOADS: dict[str, tuple[str, ...]] = {
    "metrics": ("gymnasium", "mujoco", "torch", "pyarrow", "matplotlib", "zmq"),
    "errors": ("numpy",),
    "vocabulary": ("numpy",),
    "fileio": ("numpy",),
    "numerics": ("torch",),
    "sources": ("gymnasium", "mujoco", "torch"),
    "report": ("gymnasium", "mujoco", "torch"),
    "interventions": ("mujoco", "torch"),
    "policies": ("gymnasium", "mujoco"),
}
"""Third-party packages a part must not load at run time (the heavy ones it has no use for)."""

RUNTIME_FORBIDDEN: dict[str, tuple[str, ...]] = {
    "sources": ("sim", "policies"),
    "report": ("sim", "policies"),
    "evaluation": ("poses",),
}
"""Parts whose modules a run-time import must not load even through a permitted part (report may read the
rollout store through ``evaluation.store`` but must never bring in the simulator or a policy; evaluation reads
pose interventions through ``interventions.pose_conditions`` but never loads ``poses``, which the swaps in
``interventions.pose_swap`` import)."""


@dataclass(frozen=True)
class Violation:
    path: str
    line: int
    part: str
    imported: str
    why: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.part} → {self.imported}: {self.why}"


def part_of(module: str) -> str:
    """``handprior.metrics.rates`` → ``metrics``; ``handprior`` → ``__init__``."""
    pieces = module.split(".")
    return pieces[1] if len(pieces) > 1 else "__init__"


def module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def reachable(source: str) -> set[str]:
    """The parts ``source`` may load at run time: those it may import, and theirs, transitively."""
    seen, todo = {source}, [source]
    while todo:
        for target in MAY_IMPORT.get(todo.pop(), ()):
            if target == "*":
                return set(MAY_IMPORT)
            if target not in seen:
                seen.add(target)
                todo.append(target)
    return seen


def allowed(source: str, target: str) -> bool:
    rules = MAY_IMPORT.get(source)
    if rules is None:
        return False
    return target == source or "*" in rules or target in rules


def _imported_modules(tree: ast.AST, module: str, is_package: bool):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            yield node.lineno, name
            if name == PACKAGE:  # from handprior import sim → the part is the imported name
                for alias in node.names:
                    yield node.lineno, f"{PACKAGE}.{alias.name}"


def static_violations(src: Path) -> list[Violation]:
    found = []
    for path in sorted((src / PACKAGE).rglob("*.py")):
        module = module_name(path, src)
        source = part_of(module)
        tree = ast.parse(path.read_text(), filename=str(path))
        for line, name in _imported_modules(tree, module, path.name == "__init__.py"):
            if name != PACKAGE and not name.startswith(PACKAGE + "."):
                continue
            target = part_of(name)
            if name == PACKAGE or not _is_part(src, target):
                continue  # `import handprior` / `from handprior import CONTROL_HZ`: the light package root
            if not allowed(source, target):
                why = "forbidden import" if source in MAY_IMPORT else "part has no rule in tools/check_imports.py"
                found.append(Violation(str(path.relative_to(src.parent)), line, source, name, why))
    return found


def _type_checking_lines(tree: ast.AST) -> set[int]:
    """Lines of imports under ``if TYPE_CHECKING:`` (never run, so never part of a cycle)."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING":
            for inner in node.body:
                lines.update(range(inner.lineno, inner.end_lineno + 1))
    return lines


def import_graph(src: Path) -> dict[str, dict[str, tuple[str, int]]]:
    """Module → the project modules it imports anywhere (module level or inside a function), each with the file
    and line of its first such import. ``from a import b`` counts as importing the module ``a.b`` when it is one."""
    modules = {module_name(path, src): path for path in (src / PACKAGE).rglob("*.py")}
    graph: dict[str, dict[str, tuple[str, int]]] = {}
    for module, path in sorted(modules.items()):
        tree = ast.parse(path.read_text(), filename=str(path))
        skip = _type_checking_lines(tree)
        edges = graph.setdefault(module, {})
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or node.lineno in skip:
                continue
            for _, name in _imported_modules(ast.Module(body=[node], type_ignores=[]), module,
                                             path.name == "__init__.py"):
                targets = [name]
                if isinstance(node, ast.ImportFrom):
                    targets = [f"{name}.{a.name}" if f"{name}.{a.name}" in modules else name for a in node.names]
                for target in targets:
                    if target in modules and target != module and target != PACKAGE:
                        edges.setdefault(target, (str(path.relative_to(src.parent)), node.lineno))
    return graph


def cycle_violations(src: Path) -> list[Violation]:
    """One violation per import cycle between modules (strongly connected set), naming one loop through it."""
    graph = import_graph(src)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components: list[list[str]] = []

    def visit(module: str) -> None:  # Tarjan's strongly connected components
        index[module] = low[module] = len(index)
        stack.append(module)
        for target in graph.get(module, {}):
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    found = []
    for component in components:
        loop = _loop(graph, component)
        path, line = graph[loop[0]][loop[1]]
        found.append(Violation(path, line, part_of(loop[0]), loop[1], "import cycle: " + " → ".join(loop)))
    return found


def _loop(graph: dict[str, dict[str, tuple[str, int]]], component: list[str]) -> list[str]:
    """A shortest loop from the component's first module back to it, inside the component."""
    start, members = component[0], set(component)
    paths, todo = {start: [start]}, [start]
    while todo:
        module = todo.pop(0)
        for target in graph[module]:
            if target == start:
                return [*paths[module], start]
            if target in members and target not in paths:
                paths[target] = [*paths[module], target]
                todo.append(target)
    return component


def _is_part(src: Path, name: str) -> bool:
    return (src / PACKAGE / name / "__init__.py").is_file() or (src / PACKAGE / f"{name}.py").is_file()


_PROBE = """
import importlib, json, sys
mods = json.loads(sys.argv[1])
for m in mods:
    importlib.import_module(m)
print(json.dumps(sorted(sys.modules)))
"""


def runtime_violations(src: Path, parts: tuple[str, ...] | None = None) -> list[Violation]:
    """Import each part (or only ``parts``) in a fresh interpreter and judge what got loaded."""
    by_part: dict[str, list[str]] = {}
    for path in sorted((src / PACKAGE).rglob("*.py")):
        module = module_name(path, src)
        part = part_of(module)
        if part in ("cli", "demo", "demo_steps", "__main__") or "*" in MAY_IMPORT.get(part, ("*",)):
            continue
        if parts is not None and part not in parts:
            continue
        by_part.setdefault(part, []).append(module)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(src), os.environ.get("PYTHONPATH", "")])}
    found = []
    for part, modules in by_part.items():
        done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(modules)], capture_output=True, text=True,
                              env=env, cwd=src.parent)
        where = str((src / PACKAGE / part).relative_to(src.parent))
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["?"])[-1]
            found.append(Violation(where, 0, part, "(import failed)", last))
            continue
        loaded = json.loads(done.stdout.strip().splitlines()[-1])
        for name in loaded:
            if name == PACKAGE or not name.startswith(PACKAGE + "."):
                continue
            target = part_of(name)
            if target not in reachable(part) or target in RUNTIME_FORBIDDEN.get(part, ()):
                found.append(Violation(where, 0, part, name, "loaded at run time by importing the part"))
        for package in NEVER_LOADS.get(part, ()):
            if package in loaded:
                found.append(Violation(where, 0, part, package, "third-party package loaded at run time"))
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[1] / "src")
    parser.add_argument("--static-only", action="store_true", help="skip the run-time check")
    args = parser.parse_args(argv)
    src = args.src.resolve()
    violations = static_violations(src) + cycle_violations(src)
    if not args.static_only:
        violations += runtime_violations(src)
    for violation in violations:
        print(violation, file=sys.stderr)
    if violations:
        print(f"{len(violations)} forbidden import(s); the rules are in docs/architecture.md", file=sys.stderr)
        return 1
    print("imports follow docs/architecture.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
