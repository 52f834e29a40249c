"""Every document a docstring, notebook or README cites is in the repository, section included."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [p for d in ("pharl_lib", "tests", "benchmarks", "notebooks") for p in (ROOT / d).rglob("*.py")]
SOURCES += [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# "docs/physics.md §1, §2", "``docs/physics.md`` §6", "docs/design.md §6-7", "docs/datasets.md §3d"
CITE = re.compile(r"docs/([\w-]+\.md)`{0,2}((?:[ ,;]*§\s*\d+(?:-\d+)?[a-z]?)*)")
SECTION = re.compile(r"§\s*(\d+)(?:-(\d+))?([a-z])?")


def _sections(doc: Path) -> dict[str, list[str]]:
    """'N' -> the sub-headings of '## N.' (their first token, e.g. '1a.' or '(d)')."""
    out, cur = {}, None
    for line in doc.read_text().splitlines():
        if m := re.match(r"## (\d+)\.", line):
            cur = out.setdefault(m.group(1), [])
        elif line.startswith("### ") and cur is not None:
            cur.append(line.split()[1])
    return out


def _citations():
    for src in SOURCES:
        for m in CITE.finditer(src.read_text()):
            yield src.relative_to(ROOT), m.group(1), SECTION.findall(m.group(2))


def test_cited_docs_and_sections_exist():
    missing = []
    for src, name, secs in _citations():
        doc = ROOT / "docs" / name
        if not doc.is_file():
            missing.append(f"{src}: docs/{name}")
            continue
        have = _sections(doc)
        for a, b, sub in secs:
            for n in range(int(a), int(b or a) + 1):
                subs = have.get(str(n))
                if subs is None or (sub and f"{n}{sub}." not in subs and f"({sub})" not in subs):
                    missing.append(f"{src}: docs/{name} §{n}{sub}")
    assert not missing, missing


def test_the_checker_sees_citations():
    cited = {(name, tuple(s)) for _, name, secs in _citations() for s in secs}
    assert ("physics.md", ("1", "", "a")) in cited and ("design.md", ("7", "", "")) in cited


def test_nothing_points_outside_the_repository():
    outside = re.compile(r"\.\./shared|shared/(?:docs|paper|data)|DESIGN\.md|\bDESIGN §")
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in SOURCES if p.name != "test_docs.py"
            for i, line in enumerate(p.read_text().splitlines(), 1) if outside.search(line)]
    assert not hits, hits
