"""The library's rooms import downwards only: physics below SimFall below data (tools/import_graph.py)."""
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
    assert "pharl_lib.physics.humanoid" in graph["pharl_lib.physics.view"]          # from . import humanoid
    assert "pharl_lib.physics.render" in graph["pharl_lib.physics.view"]            # inside a function
    assert "pharl_lib.simfall.generate" in graph["pharl_lib.pipeline"]              # from .simfall.generate


def test_physics_imports_neither_data_nor_simfall(graph):
    bad = {m: sorted(d for d in deps if d.startswith(("pharl_lib.data", "pharl_lib.simfall")))
           for m, deps in graph.items() if m.startswith("pharl_lib.physics")}
    assert not {m: d for m, d in bad.items() if d}, bad


def test_simfall_does_not_import_data(graph):
    bad = {m: sorted(d for d in deps if d.startswith("pharl_lib.data"))
           for m, deps in graph.items() if m.startswith("pharl_lib.simfall")}
    assert not {m: d for m, d in bad.items() if d}, bad


def test_rooms_form_no_cycle(ig, graph):
    rooms = ig.room_graph(graph)
    rooms.pop("pharl_lib", None)             # the root package (sets MUJOCO_GL) is imported by all
    state: dict = {}

    def visit(r, stack):
        if state.get(r) == "done":
            return
        assert state.get(r) != "open", " -> ".join(stack + [r])
        state[r] = "open"
        for d in rooms.get(r, ()):
            if d != "pharl_lib":
                visit(d, stack + [r])
        state[r] = "done"

    for r in rooms:
        visit(r, [])
