"""Every module a doc, docstring or comment cites exists in the repository.

Three kinds of citation are checked: a path ending in ``.py`` (``pharl_lib/physics/labels.py``,
``learning/distributed.py``, ``tools/import_graph.py``, or a bare file name); a dotted name under
``pharl_lib`` (``pharl_lib.seeding.rng``: the module, and the name it defines); and, inside the
library, a Sphinx role whose target starts with a dot, resolved in the citing file's own package (in
``pharl_lib/simfall/backend.py`` a ``:mod:`` role on ``.scenarios`` names ``pharl_lib.simfall.scenarios``).
A path is looked up from the repository root, from ``pharl_lib/``, and from the citing file's folder and
the folders above it; a bare file name on a Markdown line that names folders (a row of
docs/architecture.md) also in those folders. Markdown pages are read whole, Python files by their
comments and docstrings (code that imports a missing module fails on its own). Figure stems, artifact
paths and config fields (``train.epochs``) are none of these, so they are not checked.
"""
import ast
import io
import re
import tokenize
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "pharl_lib"
PAGES = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
# benchmarks/*.py is not read yet: its studies are moving to pharl_lib/studies/ (read there); add it after
PY_DIRS = ("pharl_lib", "tools", "tests", "notebooks", "benchmarks")

PATH = re.compile(r"(?<![\w/.<>-])((?:[A-Za-z_][\w-]*/)*[A-Za-z_]\w*\.py)(?![\w/])")   # a path ending in .py
FOLDER = re.compile(r"(?<![\w/.<>-])((?:\w+/)+)(?![\w<])")                            # pharl_lib/pose/, plots/
DOTTED = re.compile(r"(?<![\w.])(pharl_lib(?:\.\w+)+)")
RELATIVE = re.compile(r":(?:mod|func|class|data|meth|attr|exc|obj):`~?(\.+\w[\w.]*)`")


def prose_lines(path: Path):
    """(line number, text) of the prose of ``path``: every line of a Markdown page; the comments and the
    statement-level strings (docstrings) of a Python file."""
    text = path.read_text()
    if path.suffix == ".md":
        yield from enumerate(text.splitlines(), 1)
        return
    prev = tokenize.NEWLINE
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT or (tok.type == tokenize.STRING and prev in (
                tokenize.NEWLINE, tokenize.NL, tokenize.INDENT, tokenize.DEDENT)):
            for k, line in enumerate(tok.string.splitlines()):
                yield tok.start[0] + k, line
        if tok.type not in (tokenize.COMMENT, tokenize.NL):
            prev = tok.type


def sources() -> list[Path]:
    return [p for p in PAGES if p.is_file()] + [p for d in PY_DIRS for p in sorted((ROOT / d).rglob("*.py"))]


@lru_cache(maxsize=None)
def defined_names(module: Path) -> frozenset | None:
    """The top-level names a module defines or imports; None when it resolves names lazily (``__getattr__``)."""
    names = set()
    for node in ast.parse(module.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        else:                                                  # assignments, also under an if / try
            names.update(n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store))
    return None if "__getattr__" in names else frozenset(names)


def module_file(dotted: str) -> Path | None:
    base = ROOT.joinpath(*dotted.split("."))
    return next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()), None)


def dotted_missing(dotted: str) -> str | None:
    """Why ``pkg.mod.name`` does not resolve, None when it does: after the longest prefix that is a module,
    the next component must be a name that module defines (a submodule is a longer prefix)."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        mod = module_file(".".join(parts[:k]))
        if mod is None:
            continue
        names = defined_names(mod)
        if k == len(parts) or names is None or parts[k] in names:
            return None
        return f"{'.'.join(parts[:k])} has no {parts[k]}"
    return f"no module {parts[0]}"


def relative_missing(ref: str, citing: Path) -> str | None:
    """Why the relative reference ``ref`` (``.metrics.pcr``, ``..seeding``) made in ``citing`` does not resolve."""
    rel = citing.relative_to(ROOT) if citing.is_relative_to(ROOT) else None
    if rel is None or rel.parts[0] != PACKAGE:
        return "a relative reference outside the library"
    package = list(rel.parent.parts)
    dots = len(ref) - len(ref.lstrip("."))
    return dotted_missing(".".join(package[: len(package) - dots + 1] + [ref.lstrip(".")]))


def line_folders(line: str) -> list[str]:
    """The folders a Markdown line names (``pharl_lib/pose/``, the folder of ``pharl_lib/physics/render.py``)
    and a sub-folder named inside one of them (``plots/``): where its bare file names are looked up."""
    named = [m.group(1).rsplit("/", 1)[0] for m in PATH.finditer(line) if "/" in m.group(1)]
    named += [f.rstrip("/") for f in FOLDER.findall(line)]
    found = [f for f in named if (ROOT / f).is_dir() or (ROOT / PACKAGE / f).is_dir()]
    return found + [f"{a}/{b}" for a in found for b in named if (ROOT / a / b).is_dir()]


def path_exists(cited: str, citing: Path, folders=()) -> bool:
    """Whether the path ``cited`` names a file, looked up as the module docstring says."""
    bases = [ROOT, ROOT / PACKAGE, *(ROOT / f for f in folders), citing.parent,
             *(p for p in citing.parent.parents if p.is_relative_to(ROOT))]
    return any((b / cited).is_file() for b in bases)


def placeholder(cited: str) -> bool:
    """A cited name that stands for any (``notebooks/NN_name.py``, ``pharl_lib.studies.NAME``, test_layers' toy
    package)."""
    parts = cited.replace("/", ".").split(".")
    return "NN_" in cited or cited.startswith("pkg/") or any(len(p) > 1 and p.isupper() for p in parts)


def broken_citations(files=None) -> list[str]:
    """``"file:line: citation (why)"`` for every citation in ``files`` (default: every source) that does not resolve."""
    out = []
    for src in files or sources():
        name = src.relative_to(ROOT) if src.is_relative_to(ROOT) else src
        for line_no, line in prose_lines(src):
            where = f"{name}:{line_no}"
            folders = line_folders(line) if src.suffix == ".md" else []
            out += [f"{where}: {m.group(1)} (no such file)" for m in PATH.finditer(line)
                    if not placeholder(m.group(1)) and not path_exists(m.group(1), src, folders)]
            for m in DOTTED.finditer(line):
                if not placeholder(m.group(1)) and (why := dotted_missing(m.group(1))):
                    out.append(f"{where}: {m.group(1)} ({why})")
            for m in RELATIVE.finditer(line):
                if why := relative_missing(m.group(1), src):
                    out.append(f"{where}: {m.group(1)} ({why})")
    return out


def test_every_cited_module_exists():
    broken = broken_citations()
    assert not broken, "cited modules that do not exist:\n" + "\n".join(broken)


def test_the_checker_sees_what_is_missing(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "| `pharl_lib/physics/render.py`, `labeller_view.py`, `view.py` | `pharl_lib/evaluation/` (`plots/`: `style.py`, `nosuch.py`) |\n"
        "the `pharl_lib/nosuch.py`, `learning/nosuch.py`, `learning/train.py` and `tools/import_graph.py`\n"
        "`pharl_lib.seeding.rng`, `pharl_lib.config.Config`, `pharl_lib.seeding.nosuch`, `pharl_lib.nosuch.x`\n"
        "not citations: `figures/03_comparison.png`, `artifacts/runs/<key>/run.json`, the `train.epochs` field,\n"
        "`notebooks/NN_name.py`, e.g. and i.e.\n")
    found = [f.split(": ", 1)[1] for f in broken_citations([page])]
    assert found == ["view.py (no such file)", "nosuch.py (no such file)", "pharl_lib/nosuch.py (no such file)",
                     "learning/nosuch.py (no such file)", "pharl_lib.seeding.nosuch (pharl_lib.seeding has no nosuch)",
                     "pharl_lib.nosuch.x (pharl_lib has no nosuch)"], found
    assert all(f.startswith(f"{page}:") for f in broken_citations([page]))


def test_relative_references_resolve_in_the_citing_package(tmp_path):
    backend = ROOT / PACKAGE / "simfall" / "backend.py"
    assert relative_missing(".scenarios", backend) is None
    assert relative_missing(".episode.simulate", backend) is None
    assert relative_missing(".simulate", backend) == "pharl_lib.simfall has no simulate"
    assert relative_missing("..seeding.rng", backend) is None
    code = tmp_path / "code.py"          # outside the library; only comments and docstrings are read
    code.write_text('"""See :mod:`.scenarios`."""\nx = "nosuch/thing.py"  # and nosuch.py\n')
    assert [f.split(": ", 1)[1] for f in broken_citations([code])] == [
        ".scenarios (a relative reference outside the library)", "nosuch.py (no such file)"]


def test_lazy_packages_and_reexports_count_as_defining_their_names():
    assert dotted_missing("pharl_lib.config.load_config") is None           # defined, or re-exported
    assert dotted_missing("pharl_lib.simfall.episode.simulate") is None
    assert dotted_missing("pharl_lib.simfall.simulate") == "pharl_lib.simfall has no simulate"
