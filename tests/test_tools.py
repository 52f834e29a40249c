"""tools/compare_tables.py: the byte-identity check of `make identical`."""
import importlib.util
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_compare_tables_names_each_differing_or_missing_table(tmp_path, capsys):
    ct = _load("compare_tables")
    ref, rerun = tmp_path / "ref", tmp_path / "rerun"
    ref.mkdir(), rerun.mkdir()
    (ref / "a.csv").write_text("x\n1\n"), (rerun / "a.csv").write_text("x\n1\n")
    assert ct.main([str(ref), str(rerun)]) == 0
    (ref / "b.csv").write_text("x\n1.0\n"), (rerun / "b.csv").write_text("x\n1.00\n")   # same number, other bytes
    (rerun / "c.csv").write_text("x\n")
    assert ct.compare(ref, rerun) == {"a.csv": "identical", "b.csv": "differs", "c.csv": "missing"}
    assert ct.main([str(ref), str(rerun)]) == 1
    assert "1 of 3 CSV tables byte-identical" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert ct.main([str(ref), str(tmp_path / "empty")]) == 1           # nothing compared is not a pass
