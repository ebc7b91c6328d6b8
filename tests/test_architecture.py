"""House rules that CI keeps: short functions, and (with lint-imports in make test) the layers."""

import ast
from pathlib import Path

SOPHY = Path(__file__).resolve().parents[1] / "sophy"
MAX_LINES = 66  # "about 60"
REASON = "Over 60 lines on purpose"


def _functions():
    for path in sorted(SOPHY.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                above = "\n".join(lines[max(0, first - 4):first - 1])
                yield path.relative_to(SOPHY.parent), node, node.end_lineno - node.lineno + 1, REASON in above


def test_no_function_is_long_without_a_stated_reason():
    long = [f"{p}:{n.lineno} {n.name} ({k} lines)" for p, n, k, reason in _functions() if k > MAX_LINES and not reason]
    assert not long, "split these, or say why in a comment above them: " + "; ".join(long)


def test_the_stated_reasons_are_for_long_functions_only():
    stale = [f"{p}:{n.lineno} {n.name}" for p, n, k, reason in _functions() if reason and k <= MAX_LINES]
    assert not stale, stale
