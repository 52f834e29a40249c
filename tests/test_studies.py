"""The studies wing and the benchmarks: what runs, what may be imported, and where.

A study (``pharl_lib/studies/NAME.py``) has a ``main`` and runs as ``python -m pharl_lib.studies.NAME``; the
modules the studies share have none. A study imports public names only and no other study, and a benchmark
(``benchmarks/``) imports public names only and leaves ``sys.path`` alone: every private name it needs is
made public in its home module, and ``import pharl_lib`` works through the environment's path file.
"""
import ast
import re
from pathlib import Path

from pharl_lib import studies
from pharl_lib.studies.__main__ import main as list_studies

ROOT = Path(__file__).resolve().parents[1]
STUDY_DIR = ROOT / "pharl_lib" / "studies"
BENCH_DIR = ROOT / "benchmarks"
NAMEDTUPLE_API = {"_asdict", "_replace", "_fields", "_make"}


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def reaches_into_private(src: Path) -> list[str]:
    """'file:line name' of every private name ``src`` imports (``from m import _x``, ``import m._x``) or reads
    off another object (``m._x``, ``obj._x``; ``self._x`` and ``cls._x`` are the class's own)."""
    out = []
    for node in ast.walk(ast.parse(src.read_text(), str(src))):
        names = []
        if isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names] + (node.module or "").split(".")
        elif isinstance(node, ast.Import):
            names = [p for a in node.names for p in a.name.split(".")]
        elif isinstance(node, ast.Attribute) and not (isinstance(node.value, ast.Name)
                                                       and node.value.id in ("self", "cls")):
            names = [node.attr] if node.attr not in NAMEDTUPLE_API else []
        where = src.relative_to(ROOT) if src.is_relative_to(ROOT) else src
        out += [f"{where}:{node.lineno} {n}" for n in names if _private(n)]
    return out


def imported_studies(src: Path) -> list[str]:
    """The studies ``src`` (a module of ``pharl_lib/studies/``) imports."""
    out = []
    for node in ast.walk(ast.parse(src.read_text(), str(src))):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level == 1:             # from .x import ..., from . import x
                mods = [mod] if mod else [a.name for a in node.names]
            elif mod.startswith("pharl_lib.studies"):
                mods = [mod.split(".")[2]] if mod.count(".") >= 2 else [a.name for a in node.names]
            else:
                mods = []
            out += [m.split(".")[0] for m in mods if m.split(".")[0] in studies.STUDIES]
        elif isinstance(node, ast.Import):
            out += [a.name.split(".")[2] for a in node.names if a.name.startswith("pharl_lib.studies.")]
    return out


def _modules(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))


def test_every_module_of_the_wing_is_a_study_or_shared():
    names = {p.stem for p in _modules(STUDY_DIR)}
    assert names == set(studies.STUDIES) | set(studies.SHARED), names ^ (set(studies.STUDIES) | set(studies.SHARED))
    assert not set(studies.STUDIES) & set(studies.SHARED)
    for p in _modules(STUDY_DIR):
        tree = ast.parse(p.read_text())
        has_main = any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)
        runs = "if __name__ == \"__main__\":" in p.read_text()
        assert (has_main and runs) == (p.stem in studies.STUDIES), f"{p.name}: main {has_main}, runs as -m {runs}"
        assert ast.get_docstring(tree), f"{p.name}: no module docstring (make studies lists its first paragraph)"


def test_studies_import_public_names_and_no_other_study():
    private = [hit for p in _modules(STUDY_DIR) for hit in reaches_into_private(p)]
    assert not private, private
    crossing = {p.stem: imported_studies(p) for p in _modules(STUDY_DIR) if imported_studies(p)}
    assert not crossing, f"studies importing studies (move the shared code to a shared module): {crossing}"


def test_benchmarks_leave_sys_path_alone_and_import_public_names():
    benches = sorted(BENCH_DIR.glob("*.py"))
    assert len(benches) > 5
    edits = [f"{p.relative_to(ROOT)}:{i}" for p in benches for i, line in enumerate(p.read_text().splitlines(), 1)
             if re.search(r"sys\.path\.(insert|append)|sys\.path\s*=|\bsite\.addsitedir", line)]
    assert not edits, edits
    private = [hit for p in benches for hit in reaches_into_private(p)]
    assert not private, private


def test_the_checks_see_a_private_name_and_a_study_import(tmp_path):
    src = tmp_path / "probe.py"
    src.write_text("from ..physics.rollout import _Run\nfrom . import levers\nfrom .selection import deep_merge\n"
                   "import pharl_lib.studies.learning\nx = R._track_controls(1)\ny = self._own\nz = r._asdict()\n")
    assert [h.split()[1] for h in reaches_into_private(src)] == ["_Run", "_track_controls"]
    assert imported_studies(src) == ["levers", "learning"]


def test_the_listing_names_every_study(capsys):
    assert list_studies(["--names"]) == 0
    assert capsys.readouterr().out.split() == list(studies.STUDIES)
    assert list_studies([]) == 0
    out = capsys.readouterr().out
    assert all(f"python -m pharl_lib.studies.{n}\n" in out for n in studies.STUDIES)


def test_make_studies_exists_and_make_paper_runs_no_study():
    make = (ROOT / "Makefile").read_text()
    assert re.search(r"^studies: env  ## ", make, re.M)
    paper = re.search(r"^paper:.*?(?=^\S)", make, re.M | re.S).group(0)
    assert "studies" not in paper and "levers" not in paper and "learning" not in paper
