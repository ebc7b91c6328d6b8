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
          "orchestration": 6, "selection": 7, "reports": 8, "cli": 9}  # ARCHITECTURE.md's layer table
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


def _module_of(rel: Path) -> str:
    parts = list(rel.with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the sophy modules it imports (lazy imports inside functions included); an
    import of a name from a package counts as its module when there is one of that name."""
    modules = {_module_of(p.relative_to(SOPHY.parent)) for p in SOPHY.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for path in sorted(SOPHY.rglob("*.py")):
        me = _module_of(path.relative_to(SOPHY.parent))
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                if t in modules and t != me:
                    graph[me].add(t)
                    break
    return graph


def test_no_import_circle():
    # The "No import circles" contract of lint-imports, read again from the source: a circle
    # among modules, through any path, is a failure (a package importing its own modules in
    # its __init__ is not one: nothing in sophy does).
    graph, state, circles = _import_graph(), {}, []

    def visit(m: str, path: list[str]) -> None:
        state[m] = "open"
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                circles.append(" -> ".join(path[path.index(n):] + [n]))
            elif n not in state:
                visit(n, path + [n])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not circles, circles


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
