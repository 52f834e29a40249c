"""tools/compare_tables.py: `make identical`'s checks, byte for byte and (another machine) cell by cell."""
import importlib.util
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod                                               # dataclasses look their module up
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


# ------------------------------------------------------------------------------------- numeric mode
TOLERANCES = """# a test's tolerance table
table,column,atol,rtol,basis
*,train_s,inf,0,not compared: the machine's speed
*,seeds,0,0,exact: counts
*,*_std,0.02,0,placeholder: seed spread
*,*,0.01,0.001,derived: for the test
"""


def _tables(tmp_path, rerun_edit=None, name="03_comparison_world"):
    """A reference and a re-run folder, each with a table the project writes (tables.write_table of a
    seed_table-shaped frame), the re-run's frame passed through ``rerun_edit`` first."""
    import pandas as pd

    from pharl_lib.evaluation import tables

    df = pd.DataFrame({"method": ["vanilla", "pharl", "random"], "seeds": [3, 3, 1],
                       "spearman_rho": [0.2232, 0.4160, 0.0123], "spearman_rho_std": [0.01, 0.012, float("nan")],
                       "poa_macro": [0.6221, 0.7983, 0.5012], "train_s": [310.0, 402.5, 0.0]})
    ref, rerun = tmp_path / "ref", tmp_path / "rerun"
    tables.write_table(df, name, out_dir=ref)
    tables.write_table(rerun_edit(df.copy()) if rerun_edit else df, name, out_dir=rerun)
    tol = tmp_path / "tolerances.csv"
    tol.write_text(TOLERANCES)
    return ref, rerun, tol


def _numeric(ct, ref, rerun, tol, capsys):
    rc = ct.main(["--numeric", "--tolerances", str(tol), str(ref), str(rerun)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_numeric_mode_passes_within_the_column_tolerances(tmp_path, capsys):
    ct = _load("compare_tables")

    def moved(df):   # another machine: every learned number a little off, timings anywhere
        df["spearman_rho"] += [0.004, -0.009, 0.0]
        df["spearman_rho_std"] += [0.018, 0.0, 0.0]                      # NaN stays NaN: equal
        df["train_s"] *= 3
        return df

    ref, rerun, tol = _tables(tmp_path, moved)
    assert ct.main([str(ref), str(rerun)]) == 1                          # not byte-identical
    capsys.readouterr()
    rc, out, _ = _numeric(ct, ref, rerun, tol, capsys)
    assert rc == 0, out
    assert "within  03_comparison_world.csv" in out and "1 of 1 CSV tables within their tolerances" in out
    # the largest differences first, by the share of their tolerance: the std's 0.018 of 0.02 leads
    lines = out.splitlines()
    first = lines[lines.index(next(x for x in lines if x.startswith("  file"))) + 1].split("\t")
    assert first[:3] == ["  03_comparison_world.csv", "row 0 (method=vanilla)", "spearman_rho_std"]
    assert "train_s" not in out                                           # not compared
    assert "placeholders (tolerances.csv): *:*_std" in out


def test_numeric_mode_names_each_cell_beyond_its_tolerance(tmp_path, capsys):
    ct = _load("compare_tables")

    def off(df):
        df.loc[1, "spearman_rho"] = 0.385                               # 0.031 from 0.416: beyond 0.01 + 0.001 |a|
        df.loc[2, "seeds"] = 2                                          # a count: exact
        df.loc[0, "poa_macro"] = float("nan")                           # NaN against a number
        df.loc[2, "method"] = "random-init"                             # text: equal or not
        return df

    ref, rerun, tol = _tables(tmp_path, off)
    rc, out, _ = _numeric(ct, ref, rerun, tol, capsys)
    assert rc == 1 and "exceeds  03_comparison_world.csv  15 cells, 4 beyond tolerance" in out
    beyond = [x.split("\t") for x in out.splitlines() if x.endswith("<- beyond")]
    by_col = {b[2]: b for b in beyond}
    assert set(by_col) == {"spearman_rho", "seeds", "poa_macro", "method"}
    rho = by_col["spearman_rho"]
    assert rho[1] == "row 1 (method=pharl)" and rho[3:7] == ["0.416", "0.385", "0.031", "0.010416"]
    assert by_col["seeds"][5:7] == ["1", "0"] and by_col["method"][3:5] == ["random", "random-init"]
    assert "0 of 1 CSV tables within their tolerances" in out


def test_numeric_mode_refuses_tables_of_other_shapes_naming_file_and_column(tmp_path, capsys):
    ct = _load("compare_tables")
    cases = [
        (lambda df: df.assign(kendall_tau=0.1), "column 'kendall_tau' is in the re-run but not in the reference"),
        (lambda df: df.drop(columns="poa_macro"), "column 'poa_macro' is in the reference but not in the re-run"),
        (lambda df: df[["method", "seeds", "poa_macro", "spearman_rho", "spearman_rho_std", "train_s"]],
         "the columns are in another order (reference has 'spearman_rho' where the re-run has 'poa_macro')"),
        (lambda df: df.iloc[:2], "3 rows in the reference, 2 in the re-run"),
    ]
    for i, (edit, message) in enumerate(cases):
        ref, rerun, tol = _tables(tmp_path / str(i), edit)
        rc, out, err = _numeric(ct, ref, rerun, tol, capsys)
        assert rc == 2 and message in err, err
        assert str(ref / "03_comparison_world.csv") in err and str(rerun / "03_comparison_world.csv") in err
    # a tolerance table without its catch-all, or with a word for a number, is bad input too
    ref, rerun, tol = _tables(tmp_path / "tol")
    tol.write_text(TOLERANCES.replace("*,*,0.01,0.001,derived: for the test\n", ""))
    assert _numeric(ct, ref, rerun, tol, capsys)[0] == 2
    tol.write_text(TOLERANCES.replace("*,seeds,0,0", "*,seeds,zero,0"))
    rc, _, err = _numeric(ct, ref, rerun, tol, capsys)
    assert rc == 2 and "row 2 (*, seeds): atol and rtol must be numbers" in err


def test_committed_tolerances_cover_every_committed_table():
    """tools/table_tolerances.csv reads, and every table in figures/ agrees with itself under it."""
    ct = _load("compare_tables")
    figures = TOOLS.parent / "figures"
    tolerances = ct.read_tolerances()
    verdicts, cells = ct.compare_numeric(figures, figures, tolerances)
    assert len(verdicts) == len(list(figures.glob("*.csv"))) and set(verdicts.values()) == {"within"}
    assert cells and all(c.diff == 0 for c in cells)
    assert all(t.basis.split(":")[0] in ("exact", "not compared", "placeholder", "measured", "derived")
               for t in tolerances)
