"""House rules that CI keeps: short functions, and a worker that leaves the race to the race.
The layers, import circles, Ray and MLflow are lint-imports' contracts (pyproject.toml), which
`make test` checks before these."""

import ast
from pathlib import Path

SOPHY = Path(__file__).resolve().parents[1] / "sophy"
MAX_LINES = 60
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


def test_the_rollout_worker_leaves_the_race_set_up_to_the_race():
    """The worker launches, seats and parks cars through its race: it calls no method of the
    world or of the delays, and sets no time limit of its own."""
    tree = ast.parse((SOPHY / "rollout" / "worker.py").read_text())
    wrong = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            owner = node.func.value
            name = owner.attr if isinstance(owner, ast.Attribute) else getattr(owner, "id", "")
            if name in ("world", "delay"):
                wrong.append(f"line {node.lineno}: {name}.{node.func.attr}()")
        if isinstance(node, ast.keyword) and node.arg == "time_limit_s":
            wrong.append(f"line {node.lineno}: time_limit_s=")
    assert not wrong, wrong


def test_no_module_imports_another_ones_private_names():
    wrong = []
    for path in sorted(SOPHY.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sophy"):
                wrong += [f"{path.relative_to(SOPHY.parent)}:{node.lineno} {a.name}" for a in node.names
                          if a.name.startswith("_")]
    assert not wrong, wrong
