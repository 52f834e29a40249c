"""The library imports downwards only: physics below SimFall below data, and no import cycle between rooms or
between modules (tools/import_graph.py)."""
import importlib.util
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


@pytest.fixture(scope="module")
def ig():
    spec = importlib.util.spec_from_file_location("import_graph", TOOLS / "import_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def graph(ig):
    return ig.module_graph()


def test_graph_sees_lazy_and_relative_imports(graph):
    assert "pharl_lib.physics.humanoid" in graph["pharl_lib.physics.labeller_view"]          # from . import humanoid
    assert "pharl_lib.physics.render" in graph["pharl_lib.physics.labeller_view"]            # inside a function


def _package(tmp_path, files: dict) -> Path:
    root = tmp_path / "pkg"
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_graph_resolves_submodules_and_finds_cycles(ig, tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "from .a import f\n",
        "a.py": "from .sub import g\ndef f():\n    from . import b\n",       # lazy, relative
        "b.py": "import pkg.sub.c\n",
        "sub/__init__.py": "from .c import h\ng = 1\n",                      # re-exports its submodule
        "sub/c.py": "from . import d\nimport pkg\n",                        # a submodule; the root package
        "sub/d.py": "from .. import b\n",                                   # closes b -> sub.c -> sub.d -> b
    })
    g = ig.module_graph(root)
    assert g["pkg.a"] == {"pkg.sub", "pkg.b"} and g["pkg.b"] == {"pkg.sub.c"}
    assert g["pkg.sub.c"] == {"pkg.sub.d", "pkg"}                  # "from . import d": the module, not pkg.sub
    assert ig.cycles(g, root="pkg") == [["pkg.b", "pkg.sub.c", "pkg.sub.d", "pkg.b"]]
    assert ig.cycles({"x": {"x"}, "y": set()}) == [["x", "x"]]
    (root / "sub" / "d.py").write_text("")
    # pkg -> a -> sub -> sub.c -> pkg is left: edges into the root package close no cycle
    assert ig.cycles(ig.module_graph(root), root="pkg") == []


def test_physics_imports_neither_data_nor_simfall(graph):
    bad = {m: sorted(d for d in deps if d.startswith(("pharl_lib.data", "pharl_lib.simfall")))
           for m, deps in graph.items() if m.startswith("pharl_lib.physics")}
    assert not {m: d for m, d in bad.items() if d}, bad


def test_simfall_does_not_import_data(graph):
    bad = {m: sorted(d for d in deps if d.startswith("pharl_lib.data"))
           for m, deps in graph.items() if m.startswith("pharl_lib.simfall")}
    assert not {m: d for m, d in bad.items() if d}, bad


def _shown(cycles) -> str:
    return "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_rooms_form_no_cycle(ig, graph):
    found = ig.cycles(ig.room_graph(graph))     # the root package (sets MUJOCO_GL) is imported by all
    assert not found, _shown(found)


def test_modules_form_no_cycle(ig, graph):
    found = ig.cycles(graph)                    # lazy imports inside functions count too
    assert not found, _shown(found)


MAX_MODULE_LINES = 450     # a module larger than this has two jobs; split it along the seam it already has


def test_no_library_module_is_over_the_size_limit():
    root = TOOLS.parent / "pharl_lib"
    big = {str(p.relative_to(root.parent)): n for p in sorted(root.rglob("*.py"))
           if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"
