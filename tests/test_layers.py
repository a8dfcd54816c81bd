"""The library's layers: each package imports only the ones below it (function-local imports included), and no
module imports itself back through others."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "vins_lerobot"
# Lowest first; a package may import its own layer's other packages only where they do not import it back.
LAYERS = [
    {"atomic", "disk", "locks", "outputs", "seeds", "memory", "signed", "cli"},
    {"envs"},
    {"experts", "data"},
    {"policies"},
    {"checkpoints"},
    {"training", "eval"},
    {"rl", "replay"},
    {"study"},
]
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Every vins_lerobot module -> the vins_lerobot modules it imports anywhere in its body (`from p import m`
    counts as importing the module p.m where there is one)."""
    paths = list(package.rglob("*.py"))
    modules = {module_name(path, package) for path in paths}
    graph = {}
    for path in paths:
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                found |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                          for a in node.names}
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
        graph[module_name(path, package)] = {m for m in found if m.split(".")[0] == "vins_lerobot"}
    return graph


def part(module: str) -> str | None:
    """The top-level package or module of vins_lerobot that `module` belongs to (None: the package itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_part_of_the_library_has_a_layer():
    parts = {part(m) for m in imports()} - {None}
    assert parts <= set(LAYER), f"give {sorted(parts - set(LAYER))} a layer in LAYERS"


def test_no_part_imports_one_above_it():
    upward = sorted((m, i) for m, found in imports().items() for i in found
                    if part(m) and part(i) and LAYER[part(i)] > LAYER[part(m)])
    assert not upward, f"imports from a higher layer: {upward}"


def circles(graph: dict[str, set[str]]) -> list[str]:
    """The modules that reach themselves through the import graph."""
    def reachable(start: str) -> set[str]:
        seen, stack = set(), [start]
        while stack:
            for nxt in graph.get(stack.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append(nxt)
        return seen

    return sorted(m for m in graph if m in reachable(m))


def test_no_module_imports_itself_back():
    assert not circles(imports()), f"modules in an import circle: {circles(imports())}"


def test_the_check_finds_a_circle_and_a_function_local_import(tmp_path):
    fake = tmp_path / "vins_lerobot"
    for name, body in {"__init__.py": "", "envs/__init__.py": "", "envs/a.py": "from vins_lerobot.envs import b\n",
                       "envs/b.py": "import vins_lerobot.envs.a\n",
                       "data/__init__.py": "def f():\n    from vins_lerobot.study import x\n"}.items():
        (fake / name).parent.mkdir(parents=True, exist_ok=True)
        (fake / name).write_text(body)
    graph = imports(fake)
    assert circles(graph) == ["vins_lerobot.envs.a", "vins_lerobot.envs.b"]
    assert graph["vins_lerobot.data"] == {"vins_lerobot.study"}
