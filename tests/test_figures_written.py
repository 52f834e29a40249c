"""Every file in ``figures/`` has a writer in the code: no stale outputs that nothing regenerates.

The writers are found statically, from the calls that save into ``figures/``: ``tables.write_table(df,
NAME)``, ``plots.save_figure(fig, NAME)``, the plot functions' ``name=NAME`` keyword, and the benchmark
scripts' ``fig.savefig(DIR / "FILE")``, ``paths.write_csv(DIR / "FILE", ...)``,
``shutil.copyfile(SRC, DIR / "FILE")`` and ``(DIR / "FILE").write_text(...)``. A name built by an f-string (``f"04_table2_{split}"``) stands for every
file it can produce (``04_table2_*``). The writers are the notebooks, the benchmark scripts and the library
(``pharl_lib/studies/levers.py`` writes the lever study's table). Reading the code, rather than a
manifest that a run records, keeps the check free of any run: a file that no code names fails here even
when nobody has re-run the notebooks.
"""
import ast
import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "figures"
WRITER_DIRS = ("notebooks", "benchmarks", "pharl_lib")
NAME_CALLS = {"write_table", "save_figure"}          # (obj, NAME, ...): the name is the second argument
PATH_CALLS = {"savefig", "write_csv", "to_csv"}      # (DIR / "FILE", ...)
PATH_METHODS = {"write_text", "write_bytes"}         # (DIR / "FILE").write_text(...)
COPY_CALLS = {"copyfile", "copy"}                    # shutil.copyfile(SRC, DIR / "FILE")


def _pattern(node) -> str | None:
    """A string or f-string as a glob pattern (each ``{...}`` becomes ``*``); None for anything else."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "*" for v in node.values)
    return None


def _useful(p: str | None) -> bool:
    """A pattern that names something: a literal start before any ``*`` and no path separator."""
    return bool(p) and "/" not in p and not p.startswith("*") and " " not in p


def writers(sources=None) -> tuple[set[str], set[str], list[str]]:
    """(stem patterns, file-name patterns, unresolved: 'file:line' of a notebook/benchmark save call whose
    name is not a literal)."""
    if sources is None:
        sources = sorted(p for d in WRITER_DIRS for p in (ROOT / d).rglob("*.py") if ".ipynb_checkpoints" not in p.parts)
    stems, names, unresolved = set(), set(), []
    for src in sources:
        library = "pharl_lib" in src.relative_to(ROOT).parts if src.is_relative_to(ROOT) else False
        for node in ast.walk(ast.parse(src.read_text(), str(src))):
            if not isinstance(node, ast.Call):
                continue
            fn = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
            where = f"{src.relative_to(ROOT) if src.is_relative_to(ROOT) else src}:{node.lineno}"
            if fn in NAME_CALLS:
                arg = node.args[1] if len(node.args) > 1 else next((k.value for k in node.keywords if k.arg == "name"), None)
                p = _pattern(arg) if arg is not None else None
                if _useful(p):
                    stems.add(p)
                elif not library and arg is not None:
                    unresolved.append(where)
            for k in node.keywords:
                if k.arg == "name" and _useful(p := _pattern(k.value)):
                    stems.add(p)
            target = None
            if fn in PATH_CALLS and node.args:
                target = node.args[0]
            elif fn in COPY_CALLS and len(node.args) > 1:
                target = node.args[1]
            elif fn in PATH_METHODS and isinstance(node.func, ast.Attribute):
                target = node.func.value
            if isinstance(target, ast.BinOp) and isinstance(target.op, ast.Div) and _useful(p := _pattern(target.right)):
                names.add(p)
    return stems, names, unresolved


def orphans(figures: Path, stems: set[str], names: set[str]) -> list[str]:
    """Files in ``figures`` that no stem pattern (``NAME.ext``) and no file-name pattern matches."""
    out = []
    for f in sorted(figures.iterdir()):
        if f.is_file() and not any(fnmatch.fnmatchcase(f.stem, p) for p in stems) \
                and not any(fnmatch.fnmatchcase(f.name, p) for p in names):
            out.append(f.name)
    return out


def test_every_figures_file_has_a_writer():
    stems, names, _ = writers()
    stale = orphans(FIGURES, stems, names)
    assert not stale, (f"figures/ holds files that no notebook, benchmark or library code writes: {stale}; "
                       "delete them or add the code that writes them")


def test_notebook_and_benchmark_outputs_are_named_by_literals():
    _, _, unresolved = writers()
    assert not unresolved, f"save calls whose output name is not a (f-)string literal, so no check can see it: {unresolved}"


def test_the_scan_sees_each_kind_of_writer():
    stems, names, _ = writers()
    assert "01_table1" in stems                       # tables.write_table in a notebook
    assert "04_table2_*" in stems                     # an f-string name
    assert "01_simfall_*" in stems                    # a plot function's name= keyword
    assert "06_fig2_severity_kde" in stems            # plots.save_figure
    assert "03_lever_study" in stems                  # the lever study, in the library
    assert "pose_simfall.csv" in names and "pose_real_end_to_end.*" in names and "pose_real_clips.md" in names
    assert not any(p.startswith("*") for p in stems | names)   # f"{name}.csv" in a helper matches nothing


def test_an_orphan_is_reported(tmp_path):
    src = tmp_path / "nb.py"
    src.write_text('tables.write_table(t, f"07_table_{split}")\nplots.save_figure(fig, "07_fig")\n'
                   'fig.savefig(out / f"07_extra.{ext}")\ntables.write_table(t, name)\n')
    figs = tmp_path / "figures"
    figs.mkdir()
    for f in ("07_table_world.csv", "07_table_world.md", "07_fig.pdf", "07_extra.png", "07_old_table.csv"):
        (figs / f).write_text("x\n")
    stems, names, unresolved = writers([src])
    assert orphans(figs, stems, names) == ["07_old_table.csv"]
    assert unresolved == [f"{src}:4"]
