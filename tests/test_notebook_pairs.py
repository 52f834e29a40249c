"""Each notebooks/NN_name.ipynb and its jupytext pair NN_name.py hold the same cells (run `make sync`)."""
import shutil
import sys
from pathlib import Path

import jupytext
import pytest
from jupytext.config import load_jupytext_config

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
sys.path.insert(0, str(ROOT / "tools"))
import sync_notebooks  # noqa: E402


def _cells(path: Path) -> list[tuple]:
    nb = jupytext.read(path)
    return [(c.cell_type, c.source.strip(), tuple(c.metadata.get("tags", ()))) for c in nb.cells]


def test_every_notebook_has_a_pair_and_the_pairing_is_configured():
    stems = [p.stem for p in NOTEBOOKS]
    assert [s[:2] for s in stems] == [f"{i:02d}" for i in range(1, len(stems) + 1)]     # 01, 02, ... in order
    assert stems[:4] == ["01_datasets", "02_simulation_labels", "03_training", "04_baselines"]
    texts = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.py"))
    assert texts == stems, "a notebook .py without its .ipynb (or the reverse): run `make sync`"
    for nb in NOTEBOOKS:
        assert load_jupytext_config(str(nb)).formats in ("ipynb,py:percent", ["ipynb,py:percent"])  # lab pairs it
        text = nb.with_suffix(".py")
        assert text.exists(), f"{text.name} missing: run `make sync`"
        assert text.read_text().count("\n# %%") >= 5


@pytest.mark.parametrize("nb", NOTEBOOKS, ids=lambda p: p.stem)
def test_pair_is_in_sync(nb):
    ipynb, text = _cells(nb), _cells(nb.with_suffix(".py"))
    assert len(ipynb) == len(text), f"{nb.name}: {len(ipynb)} cells, its .py {len(text)}: run `make sync`"
    for i, (a, b) in enumerate(zip(ipynb, text)):
        assert a == b, f"{nb.name} cell {i} differs from its .py pair: run `make sync`"
    assert sync_notebooks.differences(nb) == []
    # the parameters cell papermill needs is tagged on both sides, and papermill's own cell is gone
    assert sum("parameters" in t for _, _, t in text) == 1
    assert not any("injected-parameters" in t for _, _, t in ipynb)


def test_an_edit_on_one_side_is_caught_and_sync_repairs_it(tmp_path):
    shutil.copy(ROOT / "notebooks" / "jupytext.toml", tmp_path)
    nb = tmp_path / NOTEBOOKS[0].name
    shutil.copy(NOTEBOOKS[0], nb)
    text = nb.with_suffix(".py")
    text.write_text(NOTEBOOKS[0].with_suffix(".py").read_text().replace("import pandas as pd", "import pandas", 1))
    assert any("cell" in d for d in sync_notebooks.differences(nb))
    outputs = [c.get("outputs") for c in jupytext.read(nb).cells]
    sync_notebooks.sync(nb)                       # the .py is newer: its inputs go into the .ipynb
    assert sync_notebooks.differences(nb) == []
    assert "import pandas\n" in jupytext.read(nb).cells[2].source + "\n"
    assert [c.get("outputs") for c in jupytext.read(nb).cells] == outputs   # outputs kept
