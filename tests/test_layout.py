"""The package's layout (the design's layers: sim and theory, analysis and stats at the bottom, then
synth and report, then workflows, paper and bench, the command line on top): no two parts of cellwet
import each other, a part imports only parts below it, and only the command line picks a matplotlib
backend. The imports are read from the source (ast), so an import inside a function counts too."""

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "cellwet"

# a part may import the parts of lower rank (and itself); cellwet/__init__ (CellwetError,
# __version__) is below everything
RANK = {"outputs": 0, "progress": 0, "parallel": 0,
        "sim": 1, "theory": 1, "analysis": 1, "stats": 1,
        "synth": 2, "report": 2, "fit": 2,
        "workflows": 3, "paper": 3, "bench": 3,
        "cli": 4}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _part(module: str) -> str | None:
    """The part of cellwet a module belongs to (``cellwet.sim.model`` -> ``sim``); None for the
    package root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _imported(tree: ast.AST, module: str, is_package: bool):
    """Every cellwet module named by an import in ``tree``, with its line."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the importing module
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name == "cellwet":  # from cellwet import stats / CellwetError
                for a in node.names:
                    sub = f"cellwet.{a.name}"
                    yield (sub if (PACKAGE / a.name).is_dir() or (PACKAGE / f"{a.name}.py").is_file()
                           else "cellwet"), node.lineno
            else:
                yield name, node.lineno


def part_imports() -> dict[tuple[str, str], list[str]]:
    """(importing part, imported part) -> the 'module:line' places that import it."""
    edges = defaultdict(list)
    for module, path in _modules():
        tree = ast.parse(path.read_text(), filename=str(path))
        src = _part(module)
        for name, line in _imported(tree, module, path.name == "__init__.py"):
            if not (name == "cellwet" or name.startswith("cellwet.")):
                continue
            dst = _part(name)
            if src and dst and src != dst:
                edges[(src, dst)].append(f"{module}:{line}")
    return dict(edges)


def _cycles(edges) -> list[list[str]]:
    """The strongly connected components with more than one part (Tarjan)."""
    graph = defaultdict(set)
    for a, b in edges:
        graph[a].add(b)
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(set(graph) | {b for _, b in edges}):
        if v not in index:
            visit(v)
    return out


def test_the_import_reader_sees_imports_inside_functions():
    tree = ast.parse("def f():\n    from cellwet.theory import rectangle\n    from cellwet import stats\n")
    assert [n for n, _ in _imported(tree, "cellwet.sim.sweep", False)] == ["cellwet.theory", "cellwet.stats"]
    assert _cycles({("sim", "theory"): [], ("theory", "paper"): [], ("paper", "sim"): []}) == [
        ["paper", "sim", "theory"]]


def test_no_import_cycle_between_parts_of_the_package():
    edges = part_imports()
    cycles = _cycles(edges)
    detail = "; ".join(f"{a} -> {b} ({', '.join(edges[(a, b)][:3])})" for comp in cycles
                       for (a, b) in edges if a in comp and b in comp)
    assert not cycles, f"import cycles between {cycles}: {detail}"


def test_each_part_imports_only_parts_below_it():
    parts = {_part(m) for m, _ in _modules()} - {None}
    assert parts <= set(RANK), f"new part(s) {parts - set(RANK)}: give them a rank in RANK"
    upward = {(a, b): where for (a, b), where in part_imports().items() if RANK[b] >= RANK[a]}
    assert not upward, "imports at or above the importing part's layer: " + "; ".join(
        f"{a} -> {b} ({', '.join(w[:3])})" for (a, b), w in upward.items())


@pytest.mark.parametrize("root", ["cellwet", "tests"])
def test_only_the_command_line_picks_a_matplotlib_backend(root):
    base = PACKAGE.parent / root
    found = []
    for path in sorted(base.rglob("*.py")):
        if path == PACKAGE / "cli.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use"
                    and isinstance(node.func.value, ast.Name) and node.func.value.id in ("matplotlib", "mpl")):
                found.append(f"{path.relative_to(base.parent)}:{node.lineno}")
            elif (isinstance(node, ast.ImportFrom) and node.module == "matplotlib"
                  and any(a.name == "use" for a in node.names)):
                found.append(f"{path.relative_to(base.parent)}:{node.lineno}")
    assert not found, f"matplotlib.use outside cellwet/cli.py: {', '.join(found)}"
