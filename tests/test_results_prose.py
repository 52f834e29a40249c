"""tools/render_results.py: the result prose is rendered from figures/*.csv, and no result is typed by hand."""
import importlib.util
import re
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("render_results", ROOT / "tools" / "render_results.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


R = _load()
# a number with a decimal point as prose writes it ("0.261", "−0.026", "+0.060", "98.9"), not part of a name
NUMBER = re.compile(r"(?<![\w.§])[+\-\u2212]?\d*\.\d+")
CODE = re.compile(r"`[^`\n]*`")


@pytest.mark.parametrize("target", R.TARGETS, ids=lambda t: t.output)
def test_committed_prose_is_the_rendering_of_the_committed_tables(target):
    want = R.build(target).text
    have = (ROOT / target.output).read_text()
    assert have == want, f"{target.output} disagrees with figures/*.csv: run python tools/render_results.py"


def test_check_mode_agrees_and_writes_nothing(capsys):
    before = {t.output: (ROOT / t.output).read_text() for t in R.TARGETS}
    assert R.main(["--check"]) == 0
    assert {t.output: (ROOT / t.output).read_text() for t in R.TARGETS} == before


def _generated_region(target, text):
    if not target.block:
        return text, 0
    start = text.index("\n", text.index(R.BEGIN)) + 1
    return text[start:text.index(R.END)], start


@pytest.mark.parametrize("target", R.TARGETS, ids=lambda t: t.output)
def test_every_number_in_the_generated_prose_came_from_a_placeholder(target):
    rendered = R.build(target)
    region, offset = _generated_region(target, rendered.text)
    masked = CODE.sub(lambda m: " " * len(m.group(0)), region)          # file names in code spans
    typed = [m.group(0) for m in NUMBER.finditer(masked)
             if not any(a <= m.start() + offset and m.end() + offset <= b for a, b in rendered.spans)]
    assert not typed, f"{target.output}: numbers that no placeholder produced: {typed}"
    assert rendered.spans and len(NUMBER.findall(region)) >= 10   # the check sees the results


def test_check_prints_a_diff_and_fails_when_a_table_changes(tmp_path, capsys):
    figs = tmp_path / "figures"
    figs.mkdir()
    for f in (ROOT / "figures").glob("*.csv"):
        (figs / f.name).write_text(f.read_text())
    t = figs / "03_paired_pharl_vs_vanilla.csv"
    df = pd.read_csv(t)
    row = (df.split == "world") & (df.target == "union") & (df.metric == "spearman_rho")
    old, lo, hi = (float(df.loc[row, c].iloc[0]) for c in ("delta", "lo", "hi"))
    df.loc[row, "delta"] = old + 0.02
    df.to_csv(t, index=False)
    assert R.main(["--check", "--figures", str(figs)]) == 1
    diff = capsys.readouterr().out.splitlines()
    assert "--- docs/results.md (committed)" in diff and "+++ docs/results.md (from the CSVs)" in diff

    def ci(v):
        return f"**{v:+.3f} [{lo:.3f}, {hi:.3f}]**".replace("-", "\u2212")

    assert any(l.startswith("-") and ci(old) in l for l in diff)
    assert any(l.startswith("+") and ci(old + 0.02) in l for l in diff)


def _template(tmp_path, body):
    figs = tmp_path / "figures"
    figs.mkdir(exist_ok=True)
    (figs / "t.csv").write_text("method,split,rho,lo,hi,note\npharl,world,0.2611,0.0186,0.1020,a\n"
                                "vanilla,world,-0.0381,-0.1,0.05,b\npharl,test,0.3,0.1,0.5,c\n")
    src = tmp_path / "tpl.md"
    src.write_text(body)
    return src, figs


def test_placeholders_render_with_their_formats(tmp_path):
    src, figs = _template(tmp_path, "ρ {{t | method=pharl, split=world | rho}}, "
                                    "Δ {{t.csv | method=pharl, split=world | rho,lo,hi | ci}}, "
                                    "{{t | split=world | count}} rows, min {{t | * | min:rho | +.2f}}, "
                                    "{{t | method=vanilla | lo,hi | zero}}, {{t | rho>0.28 | note | s}}, "
                                    "`v1.5` and 3 seeds <!-- 0.5 in a comment -->\n")
    out = R.render_template(src, figs)
    assert out.text == ("ρ 0.261, Δ +0.261 [0.019, 0.102], 2 rows, min \u22120.04, covers 0, c, "
                        "`v1.5` and 3 seeds <!-- 0.5 in a comment -->\n")
    assert [out.text[a:b] for a, b in out.spans] == ["0.261", "+0.261 [0.019, 0.102]", "2", "\u22120.04", "covers 0", "c"]


@pytest.mark.parametrize("line, message", [
    ("the paper's ρ is 0.48 on real data", "hand-typed number '0.48'"),
    ("{{nosuch | method=pharl | rho}}", "no table"),
    ("{{t | method=pharl", "unclosed placeholder"),
    ("{{t | method=pharl, split=world | nosuch}}", "no column 'nosuch' in t.csv"),
    ("{{t | nosuch=1 | rho}}", "no column 'nosuch' in t.csv"),
    ("{{t | method=mgc | rho}}", "no row of t.csv matches 'method=mgc'"),
    ("{{t | method=pharl | rho}}", "2 rows of t.csv match 'method=pharl'"),
    ("{{t | method=pharl, split=world | rho,lo | ci}}", "format 'ci' takes 3 column(s)"),
    ("{{t | method=pharl, split=world | note}}", "not a number"),
    ("{{t | method=pharl}}", "write {{ TABLE | SELECTOR | COLUMN | FORMAT }}"),
])
def test_a_bad_template_fails_naming_its_file_and_line(tmp_path, line, message):
    src, figs = _template(tmp_path, "# Results\n\nFine: {{t | method=pharl, split=world | rho}}.\n" + line + "\n")
    with pytest.raises(R.TemplateError) as err:
        R.render_template(src, figs)
    text = str(err.value)
    assert text.startswith(f"{src}:4: "), text
    assert message in text, text


def test_the_cli_reports_a_bad_template_and_exits_2(tmp_path, monkeypatch, capsys):
    src, figs = _template(tmp_path, "ρ was 0.26 here\n")
    monkeypatch.setattr(R, "TARGETS", (R.Target(str(src), str(tmp_path / "out.md"), block=False),))
    assert R.main(["--figures", str(figs)]) == 2
    assert f"{src}:1: hand-typed number '0.26'" in capsys.readouterr().err
    assert not (tmp_path / "out.md").exists()


def test_the_readme_block_needs_its_markers(tmp_path):
    with pytest.raises(R.TemplateError, match="results:begin"):
        R.splice("# README\nno markers\n", "x\n", "README.md")
    text, _ = R.splice(f"a\n{R.BEGIN} -->\nold\n{R.END} -->\nb\n", "new\n", "README.md")
    assert text == f"a\n{R.BEGIN} -->\nnew\n{R.END} -->\nb\n"
