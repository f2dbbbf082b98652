"""The status words are spelled once, in vocabulary.py: no module compares a status with a literal ``"ok"``.

A status compared with its spelled-out word (``e["status"] == "ok"``) keeps working until the word changes, and
then silently counts nothing; comparing with ``vocabulary.OK`` fails at import. JSON keys and display words that
happen to be "ok" (``{"ok": bool}``, a table cell printing "ok") are not statuses and are allowed.
"""

from __future__ import annotations

import ast
from pathlib import Path

from handprior import vocabulary

SRC = Path(__file__).resolve().parents[1] / "src" / "handprior"


def _is_ok_literal(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return node.value == vocabulary.OK
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return any(_is_ok_literal(element) for element in node.elts)
    return False


def _names_a_status(node: ast.AST) -> bool:
    """Whether an expression reads a status: a name or attribute called ``*status*``, or ``x["...status..."]``."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.Name) and "status" in sub.id:
            return True
        if isinstance(sub, ast.Attribute) and "status" in sub.attr:
            return True
        if isinstance(sub, ast.Subscript) and isinstance(sub.slice, ast.Constant) and "status" in str(sub.slice.value):
            return True
        if isinstance(sub, ast.Call) and any(isinstance(a, ast.Constant) and "status" in str(a.value) for a in sub.args):
            return True  # e.get("status")
    return False


def ok_status_literals(source: str) -> list[int]:
    """Line numbers where a literal "ok" is compared with a status or passed as one (``status="ok"``)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(_is_ok_literal(o) for o in operands) and any(_names_a_status(o) for o in operands):
                lines.append(node.lineno)
        elif isinstance(node, ast.keyword) and node.arg and "status" in node.arg and _is_ok_literal(node.value):
            lines.append(node.value.lineno)
    return lines


def test_the_check_finds_a_status_compared_with_the_literal():
    planted = ('a = e["status"] == "ok"\nb = row.status != "ok"\nc = status in ("ok", "timeout")\n'
               'd = e.get("status") == "ok"\nf(status="ok")\n')
    assert ok_status_literals(planted) == [1, 2, 3, 4, 5]
    allowed = 'g = {"ok": True}\nh = "ok" if fine else "bad"\ni = k == "ok"\nj = e["status"] == OK\n'
    assert ok_status_literals(allowed) == []


def test_no_module_outside_vocabulary_compares_a_status_with_the_literal():
    found = {str(path.relative_to(SRC)): lines for path in sorted(SRC.rglob("*.py"))
             if path != SRC / "vocabulary.py" and (lines := ok_status_literals(path.read_text()))}
    assert found == {}, f"compare with handprior.vocabulary.OK instead: {found}"
