"""The package's import graph has no cycles, neither between modules (deferred and
type-checking-only imports included) nor between its role folders (algorithm, datasets, envs, ..., scripts)."""

import ast
from pathlib import Path

import lerobot_resample

PACKAGE_DIR = Path(lerobot_resample.__file__).parent
PACKAGE = PACKAGE_DIR.name


def module_names() -> dict[str, Path]:
    names = {}
    for path in PACKAGE_DIR.rglob("*.py"):
        parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def _imports(tree: ast.AST):
    """Every import statement, at any depth (deferred and type-checking-only ones included)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        yield from _imports(node)


def imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules `name` imports, as absolute names (a `from X import y` of a submodule names it)."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in _imports(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
            continue
        base = node.module or ""
        if node.level:
            anchor = name.split(".") if is_package else name.split(".")[:-1]
            anchor = anchor[: len(anchor) - node.level + 1]
            base = ".".join(anchor + ([base] if base else []))
        found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
    return found


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    return {
        name: {t for t in imported_modules(name, path, modules) if t in modules and t != name}
        for name, path in modules.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def folder_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    def folder(module: str) -> str | None:
        parts = module.split(".")
        return (
            parts[1]
            if len(parts) > 2 or (len(parts) == 2 and module_names_cache[module].name == "__init__.py")
            else None
        )

    folders: dict[str, set[str]] = {}
    for src, targets in graph.items():
        a = folder(src)
        if a is None:
            continue
        folders.setdefault(a, set())
        folders[a] |= {b for b in map(folder, targets) if b is not None and b != a}
    return folders


module_names_cache = module_names()


def test_every_import_of_the_package_names_one_of_its_modules():
    """Deferred imports included, which `import lerobot_resample` alone never executes."""
    broken = {
        (name, target)
        for name, path in module_names_cache.items()
        for target in imported_modules(name, path, module_names_cache)
        if target.split(".")[0] == PACKAGE and target not in module_names_cache
    }
    assert broken == set()


def test_no_import_cycles_between_modules():
    assert cycles(import_graph(module_names_cache)) == []


def test_no_import_cycles_between_role_folders():
    folders = folder_graph(import_graph(module_names_cache))
    assert {"algorithm", "datasets", "envs", "branching", "policies", "scripts", "experiment"} <= set(folders)
    assert cycles(folders) == []


def test_the_checker_finds_a_cycle_negative_control():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    graph = import_graph(module_names_cache)
    graph[f"{PACKAGE}.utils.files"] = graph[f"{PACKAGE}.utils.files"] | {f"{PACKAGE}.datasets.outputs"}
    assert cycles(graph) == [[f"{PACKAGE}.datasets.outputs", f"{PACKAGE}.utils.files"]]


# Each role folder imports only from folders before it: the lowest layers know nothing of datasets
# or envs' users, the algorithm nothing of configs or commands, and only `scripts` knows the CLI.
LAYERS = [
    "utils",
    "datasets",
    "envs",
    "branching",
    "algorithm",
    "calibration",
    "policies",
    "distributed",
    "evaluation",
    "configs",
    "pipeline",
    "experiment",
    "scripts",
]


def upward_imports(folders: dict[str, set[str]]) -> list[tuple[str, str]]:
    rank = {name: i for i, name in enumerate(LAYERS)}
    return sorted((a, b) for a, targets in folders.items() for b in targets if rank[b] >= rank[a])


def test_role_folders_import_only_the_layers_below_them():
    folders = folder_graph(import_graph(module_names_cache))
    assert set(folders) == set(LAYERS), "a new role folder: give it its place in LAYERS"
    assert upward_imports(folders) == []
    # Negative control: an algorithm module importing a config is caught.
    folders["algorithm"] = folders["algorithm"] | {"configs"}
    assert upward_imports(folders) == [("algorithm", "configs")]
