"""docs/architecture.md draws the import graph of the code: its generated section is what
tools/import_graph.py draws today, and its table of rooms names every room. After moving modules, redraw
it with ``python tools/import_graph.py --write``."""
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"


@pytest.fixture(scope="module")
def ig():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_drawing_in_the_doc_is_the_graph_of_the_code(ig):
    drawn = ig.drawn_section(DOC.read_text())
    code = ig.drawing(ig.module_graph())
    assert drawn == code, ("docs/architecture.md draws another import graph than the code has; "
                           "redraw it with: python tools/import_graph.py --write")


def test_the_drawing_layers_every_arrow_downwards(ig, tmp_path):
    root = tmp_path / "pkg"
    for name, text in {"__init__.py": "from . import base\n", "base.py": "", "mid/__init__.py": "from .. import base\n",
                       "mid/x.py": "import pkg\n", "top.py": "from .mid import x\nfrom . import base\n"}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    text = ig.drawing(ig.module_graph(root), root)
    assert "layer 2  top.py\nlayer 1  mid/\nlayer 0  base.py\n" in text
    assert "| `top.py` | 2 | `mid/`, `base.py` |" in text and "| `base.py` | 0 | nothing |" in text
    assert "`pkg` itself (its `__init__.py` sets `MUJOCO_GL` and imports `base.py`)" in text and "`mid/` do" in text
    with pytest.raises(ValueError, match="import cycle"):
        ig.layers({"a": {"b"}, "b": {"a"}})


def test_redraw_replaces_only_the_section_and_check_sees_a_stale_one(ig, tmp_path):
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    for name, text in {"__init__.py": "", "a.py": "", "sub/__init__.py": "from .. import a\n"}.items():
        (root / name).write_text(text)
    doc = tmp_path / "architecture.md"
    doc.write_text(f"# prose before\n\n{ig.BEGIN}\nstale\n{ig.END}\n\nprose after\n")
    assert ig.redraw(doc, root) and not ig.redraw(doc, root)
    text = doc.read_text()
    assert text.startswith("# prose before\n\n") and text.endswith("\n\nprose after\n")
    assert ig.drawn_section(text) == ig.drawing(ig.module_graph(root), root)
    (root / "b.py").write_text("from . import a\n")                  # a new room: the drawing is stale
    assert ig.drawn_section(doc.read_text()) != ig.drawing(ig.module_graph(root), root)
    with pytest.raises(ValueError, match="one import-graph section"):
        ig.drawn_section("no section here")


def test_the_rooms_table_names_every_room(ig):
    """Each room of the graph has a row of the doc's first table (``pharl_lib/<room>`` in its first column)."""
    text = DOC.read_text()
    first_cells = " ".join(re.findall(r"^\| ([^|]*) \|", text.split(ig.BEGIN)[0], re.M))
    rooms = sorted(r for r in ig.room_graph(ig.module_graph()) if r != "pharl_lib")
    missing = [r for r in rooms if f"pharl_lib/{r}" not in first_cells]
    assert not missing, f"docs/architecture.md's table leaves out {missing}"


def test_learning_and_evaluation_stay_off_the_simulation_side(ig):
    """What the doc says of the drawing: learning/ and evaluation/ meet physics, SimFall and the data only in
    pipeline/ and above."""
    rooms = ig.room_graph(ig.module_graph())
    assert not {r: rooms[r] & {"physics", "simfall", "data", "pose"} for r in ("learning", "evaluation")
                if rooms[r] & {"physics", "simfall", "data", "pose"}}


def test_the_package_docstring_names_every_room(ig):
    import pharl_lib

    doc = pharl_lib.__doc__
    rooms = sorted(r for r in ig.room_graph(ig.module_graph()) if r != "pharl_lib")
    missing = [r for r in rooms if not re.search(rf"(?<![\w.]){re.escape(r)}(/|\.py|\b)", doc)]
    assert not missing, f"pharl_lib/__init__.py's docstring leaves out {missing}"
