"""List source files over 600 lines and functions over 80 lines (the house limits, docs/architecture.md).

    python tools/check_sizes.py [--src src/handprior] [--max-file 600] [--max-function 80]

A function's length counts from its ``def`` (decorators included) to its last line, docstring included.
Exit 1 when anything is over a limit.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path


def oversized(src: Path, max_file: int, max_function: int) -> list[str]:
    found = []
    for path in sorted(src.rglob("*.py")):
        text = path.read_text()
        lines = text.count("\n") + (not text.endswith("\n") and bool(text))
        if lines > max_file:
            found.append(f"{path}: {lines} lines (limit {max_file})")
        for node in ast.walk(ast.parse(text, filename=str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                length = node.end_lineno - start + 1
                if length > max_function:
                    found.append(f"{path}:{node.lineno}: function {node.name} has {length} lines (limit {max_function})")
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[1] / "src" / "handprior")
    parser.add_argument("--max-file", type=int, default=600)
    parser.add_argument("--max-function", type=int, default=80)
    args = parser.parse_args(argv)
    found = oversized(args.src, args.max_file, args.max_function)
    for line in found:
        print(line)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
