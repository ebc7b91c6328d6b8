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


LAYERS = {"core": 0, "sim": 1, "env": 2, "agent": 2, "replay": 3, "scenarios": 4, "rollout": 5, "learner": 5,
          "orchestration": 6, "selection": 7, "reports": 8, "cli": 9}  # ../shared/DESIGN.md's table
ONLY_IN = {"ray": "orchestration", "mlflow": "reports"}


def _imports():
    for path in sorted(SOPHY.rglob("*.py")):
        rel = path.relative_to(SOPHY.parent)
        pkg = rel.parts[1] if len(rel.parts) > 2 else None
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                yield rel, pkg, node.lineno, node.module
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    yield rel, pkg, node.lineno, alias.name


def test_every_import_goes_down_the_layer_table_and_ray_and_mlflow_stay_home():
    # A second reading of the contract that lint-imports checks, from the source alone.
    wrong = []
    for rel, pkg, line, module in _imports():
        parts = module.split(".")
        if parts[0] == "sophy" and len(parts) > 1 and pkg in LAYERS and parts[1] in LAYERS:
            if parts[1] != pkg and LAYERS[parts[1]] >= LAYERS[pkg]:
                wrong.append(f"{rel}:{line} imports {module}")
        if parts[0] in ONLY_IN and pkg != ONLY_IN[parts[0]]:
            wrong.append(f"{rel}:{line} imports {module} outside sophy/{ONLY_IN[parts[0]]}")
    assert not wrong, wrong
