"""Dependence runs one way, in the order data flows; no import cycles (lazy imports count)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "agents", "uvfa", "experiments")

# Lowest first. A module may import its own layer or lower ones, never a higher one.
LAYERS = [
    ["envs"],
    ["agents", "uvfa"],
    ["experiments.config", "experiments.stats", "experiments.tblog"],
    [
        "experiments.worlds",
        "experiments.settings",
        "experiments.checkpoint",
        "experiments.rundir",
        "experiments.episodes",
        "experiments.evaluate_neural",
        "experiments.inflight",
    ],
    ["experiments.engine"],
    ["experiments.train_grid", "experiments.train_neural"],
    [
        "experiments.generalize_grid",
        "experiments.generalize_neural",
        "experiments.record",
        "experiments.plots",
        "experiments.artifacts",
        "experiments.bench_grid",
        "experiments.bench_point",
        "experiments.bench_cli",
        "experiments.compare",
    ],
    ["experiments.trials"],
    ["experiments.reproduce", "experiments.sweep"],
    ["experiments.bench_engine"],
    ["experiments.commands"],
    ["experiments.cli"],
]


def modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def imports_of(path: Path, known: set[str]) -> set[str]:
    """Every project module ``path`` imports, at the top or inside a function."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        out |= {n for n in names if n in known}
    return out


def layer_of(module: str) -> int:
    for i, layer in enumerate(LAYERS):
        if any(module == m or module.startswith(m + ".") for m in layer):
            return i
    raise AssertionError(f"{module} has no layer: add it to LAYERS")


def graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (package ``__init__`` files left out)."""
    mods = {k: v for k, v in modules().items() if k not in PACKAGES or k == "envs"}
    return {name: imports_of(path, set(mods)) - {name} for name, path in mods.items()}


def test_every_import_follows_the_data_flow():
    wrong = [
        f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
        for a, deps in graph().items()
        for b in deps
        if layer_of(b) > layer_of(a)
    ]
    assert not wrong, "\n".join(sorted(wrong))


def test_there_is_no_import_cycle():
    g = graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for nxt in g.get(node, ()):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join([*stack[stack.index(nxt) :], nxt]))
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for node in sorted(g):
        if node not in state:
            visit(node, [node])
    assert not cycles, "\n".join(cycles)
