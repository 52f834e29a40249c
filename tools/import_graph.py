"""Print the import graph of ``pharl_lib`` between its rooms (top-level packages and modules).

Every ``import`` is counted, also the ones inside functions (the library imports heavy modules lazily),
and relative imports are resolved. An edge ``physics -> data`` means some module under
``pharl_lib/physics`` imports something under ``pharl_lib/data``.

    python tools/import_graph.py            # room -> rooms it imports
    python tools/import_graph.py --modules  # module -> pharl_lib modules it imports
"""
from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = "pharl_lib"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE


def module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted name of a source file under ``root`` (``pharl_lib/physics/view.py`` -> ``pharl_lib.physics.view``)."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """The ``pharl_lib`` modules (dotted names) that the file at ``path`` imports, anywhere in it."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{a.name}" for a in node.names)   # "from . import humanoid" names a module
    known = {module_name(p, root) for p in root.rglob("*.py")}
    return {m for m in found if m in known and m != name}


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """``{module: {pharl_lib modules it imports}}`` for every source file under ``root``."""
    return {module_name(p, root): imports_of(p, root) for p in sorted(root.rglob("*.py"))}


def room(module: str) -> str:
    """The room of a module: its first component below ``pharl_lib`` (``pharl_lib.physics.view`` -> ``physics``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def room_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """``{room: {other rooms it imports}}``."""
    out: dict[str, set[str]] = defaultdict(set)
    for mod, deps in graph.items():
        out[room(mod)]
        for d in deps:
            if room(d) != room(mod):
                out[room(mod)].add(room(d))
    return dict(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modules", action="store_true", help="module-level edges instead of rooms")
    args = ap.parse_args()
    graph = module_graph()
    edges = graph if args.modules else room_graph(graph)
    for src in sorted(edges):
        deps = sorted(edges[src])
        print(f"{src:<34} -> {', '.join(deps) if deps else '(nothing in pharl_lib)'}")


if __name__ == "__main__":
    main()
