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

FOUNDATION = ("vocabulary", "fileio", "threads", "memory", "menagerie", "embodiment")
"""Bottom-of-the-graph modules; every part may import them (they import only each other, see below)."""

MAY_IMPORT: dict[str, tuple[str, ...]] = {
    "__init__": (),
    "vocabulary": (),
    "fileio": (),
    "threads": (),
    "memory": (),
    "menagerie": (),
    "embodiment": ("vocabulary", "menagerie"),
    "metrics": FOUNDATION,
    "interventions": FOUNDATION,
    "policies": FOUNDATION,
    "sim": FOUNDATION,
    "poses": (*FOUNDATION, "sim", "data", "evaluation"),
    "sensitivity": (*FOUNDATION, "sim", "poses", "policies", "metrics"),
    "data": (*FOUNDATION, "sim"),
    "training": (*FOUNDATION, "data", "policies"),
    "evaluation": (*FOUNDATION, "sim", "policies", "interventions", "data"),
    "rollout_video": (*FOUNDATION, "evaluation", "data", "metrics"),
    "sources": (*FOUNDATION, "evaluation", "data", "metrics"),
    "report": (*FOUNDATION, "sources", "evaluation", "metrics"),
    "demo": ("*",),
    "cli": ("*",),
    "__main__": ("cli",),
}
"""Part → the parts it may import (besides itself and the package root, whose ``__init__`` imports nothing).
``evaluation`` here means the rollout store's reader for ``sources`` and ``report``; at run time they are also
checked for never loading the simulator."""

NEVER_LOADS: dict[str, tuple[str, ...]] = {
    "metrics": ("gymnasium", "mujoco", "torch", "pyarrow", "matplotlib", "zmq"),
    "vocabulary": ("numpy",),
    "fileio": ("numpy",),
    "sources": ("gymnasium", "mujoco", "torch"),
    "report": ("gymnasium", "mujoco", "torch"),
    "interventions": ("mujoco", "torch"),
    "policies": ("gymnasium", "mujoco"),
}
"""Third-party packages a part must not load at run time (the heavy ones it has no use for)."""

RUNTIME_FORBIDDEN: dict[str, tuple[str, ...]] = {
    "sources": ("sim", "policies"),
    "report": ("sim", "policies"),
}
"""Parts whose modules a run-time import must not load even through a permitted part (report may read the
rollout store through ``evaluation.store`` but must never bring in the simulator or a policy)."""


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
        if part in ("cli", "demo", "__main__") or "*" in MAY_IMPORT.get(part, ("*",)):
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
    violations = static_violations(src)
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
