"""Print the import graph of ``pharl_lib`` between its rooms (top-level packages and modules).

Every ``import`` is counted, also the ones inside functions (the library imports heavy modules lazily),
and relative imports are resolved. An edge ``physics -> data`` means some module under
``pharl_lib/physics`` imports something under ``pharl_lib/data``. ``from pkg import sub`` with ``sub`` a
submodule is an edge to ``pkg.sub`` only; ``from pkg import name`` for a name that ``pkg/__init__.py``
defines is an edge to ``pkg``. The root package (``pharl_lib/__init__.py``: sets MUJOCO_GL) may be
imported by every module, so edges into it never close a cycle.

    python tools/import_graph.py            # room -> rooms it imports
    python tools/import_graph.py --modules  # module -> pharl_lib modules it imports
    python tools/import_graph.py --cycles   # the import cycles between rooms and between modules (exit 1 if any)
    python tools/import_graph.py --drawing  # the rooms by layer and their arrows, as docs/architecture.md shows them
    python tools/import_graph.py --write    # redraw that section of docs/architecture.md (after moving modules)
    python tools/import_graph.py --check    # exit 1 when docs/architecture.md's drawing is not the code's graph

The drawing puts each room in a layer: layer 0 imports nothing of ``pharl_lib``, and every other room
sits one above the highest room it imports, so every arrow points down. It lives in docs/architecture.md
between the two marker lines :data:`BEGIN` and :data:`END`; tests/test_architecture.py compares it with the
graph of the code.
"""
from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = "pharl_lib"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
DOC = ROOT.parent / "docs" / "architecture.md"
BEGIN = "<!-- import graph: drawn by `python tools/import_graph.py --write`; do not edit by hand -->"
END = "<!-- import graph: end -->"


def module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted name of a source file under ``root`` (``pharl_lib/physics/labeller_view.py`` -> ``pharl_lib.physics.labeller_view``)."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT, known: set[str] | None = None) -> set[str]:
    """The ``pharl_lib`` modules (dotted names) that the file at ``path`` imports, anywhere in it."""
    known = {module_name(p, root) for p in root.rglob("*.py")} if known is None else known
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
            subs = {f"{target}.{a.name}" for a in node.names} & known   # "from . import humanoid" names a module
            found.update(subs)
            if len(subs) < len(node.names):                              # a name defined in target itself
                found.add(target)
    return {m for m in found if m in known and m != name}


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """``{module: {pharl_lib modules it imports}}`` for every source file under ``root``."""
    files = sorted(root.rglob("*.py"))
    known = {module_name(p, root) for p in files}
    return {module_name(p, root): imports_of(p, root, known) for p in files}


def room(module: str) -> str:
    """The room of a module: its first component below ``pharl_lib`` (``pharl_lib.physics.labeller_view`` -> ``physics``)."""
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


def cycles(graph: dict[str, set[str]], root: str = PACKAGE) -> list[list[str]]:
    """One import cycle ``[a, b, ..., a]`` per strongly connected component of ``graph`` (a module that
    imports itself included), edges into ``root`` left out; ``[]`` when the graph is acyclic."""
    edges = {m: sorted(d for d in deps if d != root) for m, deps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def connect(v: str) -> None:   # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:   # v is the root of a component: pop it
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, ()):
                components.append(comp)

    for v in sorted(edges):
        if v not in index:
            connect(v)
    return sorted(_cycle_in(min(comp), comp, edges) for comp in components)


def _cycle_in(start: str, comp: set[str], edges: dict[str, list[str]]) -> list[str]:
    """A shortest cycle through ``start`` inside the component ``comp`` (breadth-first)."""
    parent: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in edges.get(v, ()):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parent[path[-1]])
                    return [*reversed(path), start]
                if w in comp and w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"{start} is on no cycle of its component")


def layers(rooms: dict[str, set[str]]) -> dict[str, int]:
    """``{room: layer}``: 0 for a room that imports no other room, else one above its highest import
    (the graph must be acyclic)."""
    out: dict[str, int] = {}

    def layer(r: str, seen: tuple = ()) -> int:
        if r not in out:
            if r in seen:
                raise ValueError(f"import cycle through {r}: {' -> '.join([*seen, r])}")
            out[r] = 1 + max((layer(d, (*seen, r)) for d in rooms.get(r, ())), default=-1)
        return out[r]

    for r in sorted(rooms):
        layer(r)
    return out


def shown_room(r: str, root: Path = ROOT) -> str:
    """How the drawing names a room: ``physics/`` for a package, ``paths.py`` for a module, and the root
    package (its ``__init__.py``) as ``pharl_lib``."""
    if r == root.name:
        return r
    return f"{r}/" if (root / r).is_dir() else f"{r}.py"


def drawing(graph: dict[str, set[str]], root: Path = ROOT) -> str:
    """The Markdown section docs/architecture.md shows between :data:`BEGIN` and :data:`END`: the rooms of
    ``graph`` (a :func:`module_graph`) by layer, top layer first, then every room's arrows. The root package
    stands apart: every module may import it (it sets MUJOCO_GL), so edges into it are not layered."""
    rooms = room_graph(graph)
    top_name = root.name
    root_imports = sorted(rooms.pop(top_name, set()))
    users = sorted(r for r, deps in rooms.items() if top_name in deps)
    rooms = {r: deps - {top_name} for r, deps in rooms.items()}
    level = layers(rooms)

    def order(r: str) -> tuple:
        return -level[r], shown_room(r, root)

    def named(rs) -> str:
        return ", ".join(f"`{shown_room(r, root)}`" for r in rs) or "nothing"

    lines = [BEGIN, "", f"Rooms of `{top_name}` by layer: each imports only rooms in layers below its own.", "",
             "```text"]
    for k in range(max(level.values()), -1, -1):
        lines.append(f"layer {k:<2} " + "  ".join(shown_room(r, root) for r in sorted(rooms, key=order)
                                                  if level[r] == k))
    lines += ["```", "", "| room | layer | imports |", "|---|---|---|"]
    lines += [f"| `{shown_room(r, root)}` | {level[r]} | {named(sorted(rooms[r], key=order))} |"
              for r in sorted(rooms, key=order)]
    lines += ["", f"Not layered: `{top_name}` itself (its `__init__.py` sets `MUJOCO_GL` and imports "
              f"{named(root_imports)}), which any module may import before mujoco; {named(users)} do.", "", END]
    return "\n".join(lines)


def drawn_section(text: str, where: str = "docs/architecture.md") -> str:
    """The part of ``text`` from the :data:`BEGIN` line to the :data:`END` line, both included."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"{where}: expected one import-graph section, from the line {BEGIN!r} to {END!r}")
    return text[text.index(BEGIN): text.index(END) + len(END)]


def redraw(doc: Path = DOC, root: Path = ROOT) -> bool:
    """Replace the drawn section of ``doc`` with the graph of the code under ``root``; True if it changed."""
    text = doc.read_text()
    old = drawn_section(text, str(doc))
    new = drawing(module_graph(root), root)
    if new != old:
        doc.write_text(text.replace(old, new))
    return new != old


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modules", action="store_true", help="module-level edges instead of rooms")
    ap.add_argument("--cycles", action="store_true", help="print the import cycles (rooms, then modules)")
    ap.add_argument("--drawing", action="store_true", help="print the rooms by layer, as docs/architecture.md shows them")
    ap.add_argument("--write", action="store_true", help="redraw the import-graph section of docs/architecture.md")
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/architecture.md's drawing is not the graph's")
    args = ap.parse_args()
    graph = module_graph()
    if args.drawing:
        print(drawing(graph))
        return 0
    if args.write or args.check:
        doc = DOC.relative_to(ROOT.parent)
        try:
            if args.write:
                print(f"{doc}: {'redrawn' if redraw() else 'already the graph of the code'}")
                return 0
            same = drawn_section(DOC.read_text()) == drawing(graph)
        except ValueError as exc:        # no section to compare or redraw, or an import cycle
            print(exc)
            return 1
        print(f"{doc}: " + ("the graph of the code" if same else
                            "differs from the graph of the code; run python tools/import_graph.py --write"))
        return 0 if same else 1
    if args.cycles:
        found = [("rooms", c) for c in cycles(room_graph(graph))] + [("modules", c) for c in cycles(graph)]
        for level, cycle in found:
            print(f"{level:<8} {' -> '.join(cycle)}")
        if not found:
            print("no import cycles")
        return 1 if found else 0
    edges = graph if args.modules else room_graph(graph)
    for src in sorted(edges):
        deps = sorted(edges[src])
        print(f"{src:<34} -> {', '.join(deps) if deps else '(nothing in pharl_lib)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
