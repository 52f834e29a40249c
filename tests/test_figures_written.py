"""Every file in ``figures/`` has a writer in the code, and the README's map names that writer.

The writers are found statically, from the calls that save into ``figures/``: ``tables.write_table(df,
NAME)``, ``plots.save_figure(fig, NAME)``, the plot functions' ``name=NAME`` keyword, and the studies'
``fig.savefig(DIR / "FILE")``, ``paths.write_csv(DIR / "FILE", ...)``, ``shutil.copyfile(SRC, DIR / "FILE")``
and ``(DIR / "FILE").write_text(...)``. A name built by an f-string (``f"04_table2_{split}"``) stands for every
file it can produce (``04_table2_*``). The writers are the notebooks and the studies (``pharl_lib/studies/``);
the rest of the library contributes the plot functions' names. Reading the code, rather than a manifest that a
run records, keeps the check free of any run: a file that no code names fails here even when nobody has re-run
the notebooks. The README's map ("Where the paper lives") lists every stem of ``figures/`` in its outputs
column beside the notebook or study that writes it (its "written by" column), and the scan must agree.
"""
import ast
import fnmatch
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "figures"
WRITER_DIRS = ("notebooks", "pharl_lib")               # pharl_lib/studies/ holds the studies
STUDIES = ROOT / "pharl_lib" / "studies"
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
    """(stem patterns, file-name patterns, unresolved: 'file:line' of a notebook or study save call whose
    name is not a literal)."""
    if sources is None:
        sources = sorted(p for d in WRITER_DIRS for p in (ROOT / d).rglob("*.py") if ".ipynb_checkpoints" not in p.parts)
    stems, names, unresolved = set(), set(), []
    for src in sources:
        library = src.is_relative_to(ROOT / "pharl_lib") and not src.is_relative_to(STUDIES)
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
    assert not stale, (f"figures/ holds files that no notebook, study or library code writes: {stale}; "
                       "delete them or add the code that writes them")


def test_notebook_and_study_outputs_are_named_by_literals():
    _, _, unresolved = writers()
    assert not unresolved, f"save calls whose output name is not a (f-)string literal, so no check can see it: {unresolved}"


def test_the_scan_sees_each_kind_of_writer():
    stems, names, _ = writers()
    assert "01_table1" in stems                       # tables.write_table in a notebook
    assert "04_table2_*" in stems                     # an f-string name
    assert "01_simfall_*" in stems                    # a plot function's name= keyword
    assert "06_fig2_severity_kde" in stems            # plots.save_figure
    assert "03_lever_study" in stems                  # the lever study, a study module
    assert "pose_simfall.csv" in names and "pose_real_end_to_end.*" in names and "pose_real_clips.md" in names
    assert "02_label_study.csv" in names and "embed_real_fall.csv" in names       # studies' path writes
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


# ------------------------------------------------------------------ the README's map: every stem and its writer
README = ROOT / "README.md"
MAP_HEADER = "| paper | code | outputs in `figures/` | written by |"


def _expand(token: str) -> list[str]:
    """A map entry as glob patterns: ``a_{x,y}`` -> ``a_x``, ``a_y``; ``<domain>`` -> ``*``."""
    token = re.sub(r"<[^<>]*>", "*", token)
    m = re.search(r"\{([^{}]*)\}", token)
    if not m:
        return [token]
    return [e for alt in m.group(1).split(",") for e in _expand(token[:m.start()] + alt + token[m.end():])]


def readme_map(text: str) -> list[tuple[list[str], list[Path]]]:
    """The map's rows as (stem patterns of the outputs column, writer sources of the written-by column).

    A writer is a notebook (```NN_name``` -> ``notebooks/NN_name.py``) or a study module
    (```pharl_lib.studies.NAME``` -> ``pharl_lib/studies/NAME.py``); other code spans (flags, ``make``
    targets) are left out. Raises AssertionError when the README has no such table."""
    lines = text.splitlines()
    assert MAP_HEADER in lines, f"README.md has no map table with a 'written by' column ({MAP_HEADER!r})"
    rows = []
    for line in lines[lines.index(MAP_HEADER) + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        outputs, written_by = cells[2], cells[3]
        stems = [p for tok in re.findall(r"`([^`]+)`", outputs) if re.fullmatch(r"[\w{},<>]+", tok)
                 for p in _expand(tok)]
        srcs = []
        for tok in re.findall(r"`([^`]+)`", written_by):
            if re.fullmatch(r"\d\d_\w+", tok):
                srcs.append(ROOT / "notebooks" / f"{tok}.py")
            elif tok.startswith("pharl_lib.studies."):
                srcs.append(STUDIES / f"{tok.split('.')[-1]}.py")
        rows.append((stems, srcs))
    return rows


def unmapped(figures: Path, rows) -> list[str]:
    """Problems of the map against ``figures``: stems no row lists, stems listed beside a writer that does not
    write them (by the static scan of :func:`writers`), rows without a writer, entries that match no file."""
    stems = sorted({f.name.split(".")[0] for f in figures.iterdir() if f.is_file()})
    bad = []
    for stems_p, srcs in rows:
        if not srcs or not all(s.is_file() for s in srcs):
            bad.append(f"a row for {stems_p} names no notebook or study that exists")
        for p in stems_p:
            if not any(fnmatch.fnmatchcase(s, p) for s in stems):
                bad.append(f"{p}: listed, but figures/ has no such file")
    for stem in stems:
        rows_of = [srcs for pats, srcs in rows if any(fnmatch.fnmatchcase(stem, p) for p in pats)]
        if not rows_of:
            bad.append(f"{stem}: not in the map")
            continue
        files = [f for f in figures.iterdir() if f.name.split(".")[0] == stem]
        ok = False
        for srcs in rows_of:
            st, nm, _ = writers([s for s in srcs if s.is_file()])
            ok |= any(fnmatch.fnmatchcase(f.stem, p) for p in st for f in files) \
                or any(fnmatch.fnmatchcase(f.name, p) for p in nm for f in files)
        if not ok:
            bad.append(f"{stem}: the map's writer ({', '.join(str(s.relative_to(ROOT)) for r in rows_of for s in r)}) "
                       "does not write it")
    return bad


def test_the_readme_map_names_the_writer_of_every_figure():
    bad = unmapped(FIGURES, readme_map(README.read_text()))
    assert not bad, bad


def test_the_map_check_sees_a_missing_stem_and_a_wrong_writer(tmp_path):
    figs = tmp_path / "figures"
    figs.mkdir()
    for f in ("01_table1.csv", "01_table1.md", "02_label_study.csv", "07_new.csv"):
        (figs / f).write_text("x\n")
    text = (f"{MAP_HEADER}\n|---|---|---|---|\n| a | b | `01_table1`, `02_label_study` | notebook `01_datasets` |\n"
            "| c | d | `06_gone` | study `pharl_lib.studies.label_study` (`make studies`) |\n")
    bad = unmapped(figs, readme_map(text))
    assert "07_new: not in the map" in bad
    assert "06_gone: listed, but figures/ has no such file" in bad
    assert any(b.startswith("02_label_study: the map's writer (notebooks/01_datasets.py)") for b in bad)
    assert not any(b.startswith("01_table1") for b in bad)
    assert _expand("04_table2_{world,test}") == ["04_table2_world", "04_table2_test"]
    assert _expand("01_simfall_<domain>") == ["01_simfall_*"]


def test_benchmarks_write_nothing_into_figures():
    """The speed benchmarks print; what writes ``figures/`` is a notebook or a study."""
    hits = [f"{p.relative_to(ROOT)}" for p in sorted((ROOT / "benchmarks").glob("*.py"))
            if re.search(r"figures_dir\(|write_table\(|save_figure\(|[\"']figures[\"']", p.read_text())]
    assert not hits, hits
