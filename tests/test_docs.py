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


# ------------------------------------------------------------- what the README and docs/ name exists
PAGES = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TOP = ("pharl_lib/", "notebooks/", "tests/", "benchmarks/", "tools/", "docs/", "figures/", "envs/")
TOP_FILES = {"Makefile", "environment.lock", "LICENSE", "CITATION.cff", "README.md"}
CODE = re.compile(r"```[^\n]*\n(.*?)```|`([^`\n]+)`", re.S)


def _code_tokens(page: Path):
    """(line, token) of every whitespace-separated token in the page's code spans and fenced blocks."""
    text = page.read_text()
    for m in CODE.finditer(text):
        body, start = (m.group(1), m.start(1)) if m.group(1) is not None else (m.group(2), m.start(2))
        for t in re.finditer(r"[^\s`'\"()]+", body):
            yield text.count("\n", 0, start + t.start()) + 1, t.group(0).rstrip(",.:;")


def _expand(token: str) -> list[str]:
    """``a_{x,y}`` -> ``a_x``, ``a_y``; ``a.{pdf,png}`` likewise."""
    m = re.search(r"\{([^{}]*)\}", token)
    if not m:
        return [token]
    return [e for alt in m.group(1).split(",") for e in _expand(token[:m.start()] + alt + token[m.end():])]


def _name(page: Path) -> str:
    return str(page.relative_to(ROOT)) if page.is_relative_to(ROOT) else str(page)


def _exists(path: str) -> bool:
    path = path.rstrip(".:")
    if any(ch in path for ch in "*?["):
        return any(ROOT.glob(path))
    p = ROOT / path
    return p.exists() or (p.parent.is_dir() and any(p.parent.glob(p.name + ".*")))   # a figure stem


def test_paths_named_in_the_readme_and_docs_exist():
    missing = []
    for page in PAGES:
        for line, tok in _code_tokens(page):
            if "<" in tok or "..." in tok or "…" in tok or "NN" in tok or tok.startswith("-"):
                continue
            for path in _expand(tok):
                named_path = path.startswith(TOP) or path in TOP_FILES
                figure = re.fullmatch(r"\d\d_\w+", path)       # a notebook or a figures/ stem
                if named_path and not _exists(path):
                    missing.append(f"{_name(page)}:{line}: {path}")
                elif figure and not (_exists(f"notebooks/{path}.py") or _exists(f"figures/{path}")):
                    missing.append(f"{_name(page)}:{line}: {path} (no notebook or figure of that name)")
    assert not missing, missing


def test_make_targets_and_stages_named_in_the_docs_exist():
    targets = set(re.findall(r"^([a-z][\w-]*):", (ROOT / "Makefile").read_text(), re.M))
    stages = set(re.findall(r'"(\w+)"', re.search(r"STAGES = \(([^)]*)\)", (ROOT / "pharl_lib" / "__main__.py").read_text()).group(1)))
    stages |= {"embed", "freeze"}                # the two commands beside the stages
    bad = []
    for page in PAGES:
        text = page.read_text()
        for m in CODE.finditer(text):
            code = m.group(1) or m.group(2)
            line = text.count("\n", 0, m.start()) + 1
            bad += [f"{_name(page)}:{line}: make {t}" for t in re.findall(r"\bmake ([a-z][\w-]*)", code)
                    if t not in targets]
            bad += [f"{_name(page)}:{line}: python -m pharl_lib {s}"
                    for s in re.findall(r"-m pharl_lib ([a-z]\w*)", code) if s not in stages]
    assert not bad, bad


def test_the_checkers_see_what_is_missing(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text("See `pharl_lib/nosuch.py`, `figures/06_fig1_pipeline`, `03_comparison_{world,nosuch}`\n"
                    "```bash\npython tools/render_results.py --check\nmake paper\nmake nosuchtarget\n"
                    "python -m pharl_lib train --profile cpu\npython -m pharl_lib nosuchstage\n```\n")
    monkeypatch.setitem(globals(), "PAGES", [page])
    for check, want in ((test_paths_named_in_the_readme_and_docs_exist, ["pharl_lib/nosuch.py", "03_comparison_nosuch"]),
                        (test_make_targets_and_stages_named_in_the_docs_exist, ["make nosuchtarget", "pharl_lib nosuchstage"])):
        try:
            check()
        except AssertionError as exc:
            found = exc.args[0].splitlines()[0]
        else:
            raise AssertionError(f"{check.__name__} missed {want}")
        assert all(w in found for w in want) and found.count(str(page)) == 2, found


def test_citation_and_license():
    import yaml

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT" and cff["authors"]
    paper = cff["preferred-citation"]
    assert paper["type"] == "article" and all({"given-names", "family-names"} <= set(a) for a in paper["authors"])
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert paper["title"].split(":")[0] in readme                      # the README cites the same paper
    assert all(a["family-names"] in readme for a in paper["authors"])
    assert "MIT License" in (ROOT / "LICENSE").read_text() and "own licenses" in (ROOT / "LICENSE").read_text()
