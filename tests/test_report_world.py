"""The sealed report world (docs/design.md §10; pharl_lib/pipeline/seal.py and pharl_lib/pipeline/report.py):
the seed rule, the freeze file (parse errors and unknown fields with their line, refusal under another
config, re-declaration), the access log (atomic appends that never rewrite a row), and scoring on it end to
end."""
import multiprocessing
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from pharl_lib import paths
from pharl_lib.config import SECTIONS, load_config, with_overrides
from pharl_lib.pipeline import report as RW
from pharl_lib.pipeline import seal


@pytest.fixture(autouse=True)
def freeze_folder(tmp_path, monkeypatch):
    """Every test here reads and writes a temporary freeze folder, never the committed one."""
    monkeypatch.setenv("PHARL_FREEZE", str(tmp_path / "freeze"))
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    return tmp_path / "freeze"


def _write(folder, text):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / seal.FREEZE_FILE).write_text(text)
    return folder / seal.FREEZE_FILE


GOOD = """# a comment
[[declaration]]
date = 2026-05-01
profile = "cpu"
config_hash = "0123456789ab"
report_seed = 8009
reason = "the final cpu profile"
"""


# ---------------------------------------------------------------- the seed

def test_the_report_seed_is_the_documented_rule_and_no_other_world_uses_it():
    from pharl_lib.studies.selection import SELECTION_WORLD_SEED

    assert seal.seeds_after(seal.SEED_PHRASE) == [seal.REPORT_WORLD_SEED, seal.SMOKE_REPORT_SEED] == [8009, 8011]
    used = {SELECTION_WORLD_SEED, 2001} | {load_config(p).simfall.seed for p in ("smoke", "cpu", "paper")}
    used |= {load_config(p).eval_world.seed for p in ("smoke", "cpu", "paper")}
    assert used <= seal.RESERVED_SEEDS and not {seal.REPORT_WORLD_SEED, seal.SMOKE_REPORT_SEED} & used
    assert seal.seeds_after(seal.SEED_PHRASE, 1, reserved=seal.RESERVED_SEEDS | {8009}) == [8011]   # skips reserved


def test_the_report_world_is_the_development_world_but_for_its_seed():
    cfg = load_config("cpu")
    w = RW.report_world_config(cfg, 8009)
    assert w.simfall.seed == 8009 and w.simfall.counts == cfg.eval_world.counts and w.data.datasets == ["simfall"]
    assert RW.report_world_key(cfg, 8009) != RW.report_world_key(cfg, 8011)
    with pytest.raises(seal.SealRefused, match="eval_world.seed"):
        RW.report_world_config(cfg, cfg.eval_world.seed)


# ---------------------------------------------------------------- the freeze file

def test_a_good_file_reads_back(freeze_folder):
    _write(freeze_folder, GOOD)
    (d,) = seal.read_freeze()
    assert (d.date, d.profile, d.config_hash, d.report_seed, d.reason, d.line) == (
        "2026-05-01", "cpu", "0123456789ab", 8009, "the final cpu profile", 2)


@pytest.mark.parametrize("text,line,what", [
    (GOOD.replace('profile = "cpu"', 'profile = "cpu'), 4, "does not parse"),          # unterminated string
    (GOOD.replace("report_seed = 8009", "report_seed 8009"), 6, "does not parse"),
    (GOOD + "[[declaration]\n", 8, "does not parse"),
    (GOOD.replace("reason =", "reasons ="), 7, "unknown field 'reasons'"),
    (GOOD + 'seed = 3\n', 8, "unknown field 'seed'"),                                  # lands in the declaration
    ('owner = "me"\n' + GOOD, 1, "unknown field 'owner'"),
    (GOOD + '\n[[declaration.variant]]\nsets = ["train.lr=1e-4"]\nconfig_hash = "0123456789ab"\nnote = 1\n',
     12, "unknown field 'note'"),
    (GOOD.replace('reason = "the final cpu profile"\n', ""), 2, "has no 'reason'"),
    (GOOD.replace("8009", "1000"), 6, "report_seed"),
    (GOOD.replace('"0123456789ab"', '"xyz"'), 5, "12 hex digits"),
    (GOOD.replace("2026-05-01", '"May 2026"'), 3, "YYYY-MM-DD"),
    (GOOD.replace('"cpu"', '"smoke"'), 4, "cannot be frozen"),
])
def test_a_bad_file_is_refused_with_its_line(freeze_folder, text, line, what):
    _write(freeze_folder, text)
    with pytest.raises(seal.FreezeError) as exc:
        seal.read_freeze()
    msg = str(exc.value)
    assert f"{seal.FREEZE_FILE}:{line}:" in msg and what in msg and "\n" not in msg, msg


def test_no_file_keeps_the_world_sealed():
    with pytest.raises(seal.FreezeError, match="no freeze file .*python -m pharl_lib freeze"):
        seal.check_seal(load_config("cpu"))


def test_another_config_is_refused_until_re_declared(freeze_folder):
    seal.declare("cpu", "the final cpu profile", date="2026-05-01")
    cpu = load_config("cpu")
    assert seal.check_seal(cpu).config_hash == seal.config_hash(cpu)
    other = load_config("cpu", sets=["train.epochs=6"])
    with pytest.raises(seal.SealRefused) as exc:
        seal.check_seal(other)
    msg = str(exc.value)
    assert "\n" not in msg and seal.config_hash(other) in msg and seal.config_hash(cpu) in msg
    first = (freeze_folder / seal.FREEZE_FILE).read_text()
    d = seal.declare("cpu", "six epochs after the tuning study", sets=["train.epochs=6"], date="2026-05-02")
    assert (freeze_folder / seal.FREEZE_FILE).read_text().startswith(first)          # the history stays
    assert d.number == 2 and d.report_seed == seal.REPORT_WORLD_SEED
    assert seal.check_seal(other) == d
    with pytest.raises(seal.SealRefused):
        seal.check_seal(cpu)                                                          # only the last is in force
    with pytest.raises(seal.FreezeError, match="reason"):
        seal.declare("cpu", "  ")


def test_a_variant_freezes_one_more_config(freeze_folder):
    d = seal.declare("cpu", "tuned cells", variants=[["train.lr=1e-4", "train.epochs=6"], ["train.epochs=2"],
                                                     ["train.epochs=6", "train.lr=0.0001"]])   # base, repeat: left out
    tuned = load_config("cpu", sets=["train.lr=1e-4", "train.epochs=6"])
    assert seal.check_seal(tuned) == d == seal.check_seal(load_config("cpu"))
    with pytest.raises(seal.SealRefused, match="1 variant"):
        seal.check_seal(load_config("cpu", sets=["train.lr=1e-4"]))


@pytest.mark.parametrize("section", SECTIONS)
def test_the_frozen_hash_covers_every_section_and_nothing_that_cannot_matter(section):
    cfg = load_config("cpu")
    field = {"simfall": "width", "data": "split_seed", "windows": "stride_s", "clips": "width", "motion": "noise_level",
             "physics": "friction", "train": "lr", "evaluation": "bootstrap", "eval_world": "seed"}[section]
    other = load_config("cpu", {section: {field: getattr(getattr(cfg, section), field) * 2 + 1}})
    assert seal.config_hash(other) != seal.config_hash(cfg)
    fast = load_config("cpu", {"train": {"num_threads": 1, "device": "cpu"}, "simfall": {"workers": 1},
                               "physics": {"workers": 1}, "evaluation": {"workers": 1},
                               "data": {"roots": {"le2i": "/somewhere/le2i"}}})
    assert seal.config_hash(fast) == seal.config_hash(cfg)


# ---------------------------------------------------------------- the access log

def _append(path, i):
    seal.append_access(path, "cpu", "0123456789ab", 8009, ["pharl", "vanilla"], f"purpose {i}, with a comma")


def test_appends_never_rewrite_a_row_and_a_torn_log_is_refused(tmp_path):
    log = tmp_path / "log.csv"
    _append(log, 0)
    first = log.read_bytes()
    _append(log, 1)
    assert log.read_bytes().startswith(first)
    rows = seal.read_access(log)
    assert [r["purpose"] for r in rows] == ["purpose 0, with a comma", "purpose 1, with a comma"]
    assert rows[0]["methods"] == "pharl;vanilla" and rows[0]["commit"] and rows[0]["date"].endswith("Z")
    log.write_bytes(log.read_bytes() + b"2026-05-01,abc")                             # a torn row
    with pytest.raises(seal.FreezeError, match=r"log.csv:4:"):
        _append(log, 2)
    with pytest.raises(seal.SealRefused, match="purpose"):
        seal.append_access(tmp_path / "other.csv", "cpu", "0123456789ab", 8009, ["pharl"], "")


def test_concurrent_appends_all_land_whole(tmp_path):
    log = tmp_path / "log.csv"
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.starmap(_append, [(log, i) for i in range(24)])
    rows = seal.read_access(log)
    assert sorted(int(r["purpose"].split()[1].rstrip(",")) for r in rows) == list(range(24))


def test_the_commit_is_uncommitted_when_code_differs(monkeypatch):
    def fake(stdout):
        return lambda *a, **k: subprocess.CompletedProcess(a, 0, stdout=stdout, stderr="")

    monkeypatch.setattr(seal, "git_commit", lambda: "abc1234")
    monkeypatch.setattr(seal.subprocess, "run", fake(" M pharl_lib/pipeline/runs.py\n"))
    assert seal.commit_state() == "uncommitted"
    monkeypatch.setattr(seal.subprocess, "run", fake(""))
    assert seal.commit_state() == "abc1234"


# ---------------------------------------------------------------- report_world: check, log, build

@pytest.fixture
def built(monkeypatch):
    """report_world's stage calls, recorded instead of drawing a world."""
    calls = []
    lab = pd.DataFrame({"window_id": ["w0"], "traj_id": ["t"], "split": ["world"]})
    monkeypatch.setattr(RW, "world", lambda wcfg, progress=True: calls.append(wcfg) or (None, lab))
    monkeypatch.setattr(RW, "clips", lambda wcfg, index, lab: np.zeros((1, 1, 2, 2, 3), np.uint8))
    return calls


def test_the_sealed_path_checks_then_logs_then_builds(freeze_folder, built):
    cpu = load_config("cpu")
    log = freeze_folder / seal.ACCESS_FILE
    with pytest.raises(seal.FreezeError):
        RW.report_world(cpu, "Table 2", ["pharl"])
    seal.declare("cpu", "frozen for this test", sets=["train.epochs=6"])
    with pytest.raises(seal.SealRefused, match="re-declare"):
        RW.report_world(cpu, "Table 2", ["pharl"])
    with pytest.raises(seal.SealRefused, match="nosuch"):
        RW.report_world(load_config("cpu", sets=["train.epochs=6"]), "Table 2", ["pharl", "nosuch"])
    assert not built and not log.exists()                      # refused: nothing drawn, nothing logged
    cfg = load_config("cpu", sets=["train.epochs=6"])
    rw = RW.report_world(cfg, "Table 2, 3 seeds", ["pharl", "vanilla", "pose-reference"])
    wcfg, lab, arr = rw
    assert built == [wcfg] and wcfg.simfall.seed == seal.REPORT_WORLD_SEED and set(lab.split) == {"report"}
    (row,) = seal.read_access(log)
    assert (row["config_hash"], row["methods"], row["purpose"], row["report_seed"]) == (
        seal.config_hash(cfg), "pharl;vanilla;pose-reference", "Table 2, 3 seeds", str(seal.REPORT_WORLD_SEED))
    rw.require(cfg, "vanilla")
    with pytest.raises(seal.SealRefused, match="not among the methods"):
        rw.require(cfg, "bt")
    with pytest.raises(seal.SealRefused, match="opened under"):
        rw.require(load_config("cpu"), "pharl")


def test_the_smoke_profile_is_unsealed_and_logs_under_the_artifacts(artifacts, freeze_folder, built):
    cfg = load_config("smoke")
    rw = RW.report_world(cfg, "nbval", ["pharl"])
    assert rw.seed == rw[0].simfall.seed == seal.SMOKE_REPORT_SEED != seal.REPORT_WORLD_SEED
    assert not freeze_folder.exists() and len(seal.read_access(artifacts / "freeze" / seal.ACCESS_FILE)) == 1


# ---------------------------------------------------------------- end to end on the smoke run

def test_a_run_is_scored_on_the_report_world_beside_its_development_evaluation(smoke_run, restore_torch_globals):
    from pharl_lib import pipeline

    cfg = smoke_run.cfg
    dev = (smoke_run.eval_dir / "metrics.json").read_bytes()
    rw = pipeline.report_world(cfg, "test: one run and the references", ["pharl", "random", "box-geometry",
                                                                            "pose-reference"], progress=False)
    m = pipeline.evaluate_on_report(cfg, "pharl", 0, rw)
    edir = pipeline.report_dir(cfg, "pharl", 0, rw)
    assert edir.parent == smoke_run.run_dir / "report" and (edir / "metrics.json").exists()
    assert set(m["best"]["union"]) == {"report", "train"} and "spearman_rho" in m["best"]["union"]["report"]["metrics"]
    assert m["report_world"]["seed"] == seal.SMOKE_REPORT_SEED and m["eval_world"] == m["report_world"]["key"]
    stamp = (edir / "metrics.json").stat().st_mtime_ns
    assert pipeline.evaluate_on_report(cfg, "pharl", 0, rw) == paths.read_json(edir / "metrics.json")   # cached
    assert (edir / "metrics.json").stat().st_mtime_ns == stamp
    assert (smoke_run.eval_dir / "metrics.json").read_bytes() == dev                 # the development path untouched
    t = pipeline.paired_table(cfg, "pharl", ["random"], [0], on=rw, n_boot=20)
    assert set(t.split) == {"report"} and set(t.target) == {"union", "gt_union"}
    rho = t[(t.metric == "spearman_rho") & (t.target == "union")].iloc[0]
    assert rho.a_mean == pytest.approx(m["best"]["union"]["report"]["metrics"]["spearman_rho"], abs=1e-6)
    box = pipeline.box_reference(cfg, on=rw)
    assert set(box["union"]) == {"report", "test"}
    pose = pipeline.pose_reference(cfg, on=rw)
    assert set(pose["gt_union"]) == {"report", "test"}
    with pytest.raises(seal.SealRefused, match="not among"):
        pipeline.evaluate_on_report(cfg, "vanilla", 0, rw)
    assert len(seal.read_access(paths.artifacts_root() / "freeze" / seal.ACCESS_FILE)) == 1
    # a method trained under another config (its chosen cell) is scored from that config's run, on a report
    # world opened under it: here that run is the untrained encoder's, copied, so PHARL - random is exactly 0
    variant = with_overrides(cfg, {"train": {"lr": cfg.train.lr / 10}})
    shutil.copytree(pipeline.run_dir(cfg, "random", 0), pipeline.run_dir(variant, "pharl", 0))
    rws = pipeline.report_worlds({"pharl": variant}, "test: a chosen cell", progress=False)
    assert rws["pharl"].config_hash == seal.config_hash(variant) != rw.config_hash
    tv = pipeline.paired_table(cfg, "pharl", ["random"], [0], on={**rws, "random": rw}, configs={"pharl": variant},
                               n_boot=20)
    assert set(tv.split) == {"report"} and (tv.delta == 0).all() and not (t.delta == 0).all()
    assert len(seal.read_access(paths.artifacts_root() / "freeze" / seal.ACCESS_FILE)) == 2


def test_the_freeze_command_declares_checks_and_refuses_in_one_line(freeze_folder, capsys):
    from pharl_lib.__main__ import main

    assert main(["freeze", "--profile", "cpu"]) == 2                                  # no reason
    assert main(["freeze", "--profile", "cpu", "--check"]) == 2                       # no file yet
    assert "error: no freeze file" in capsys.readouterr().err
    assert main(["freeze", "--profile", "cpu", "--reason", "final cpu", "--variant", "train.lr=1e-4;train.epochs=6"]) == 0
    assert main(["freeze", "--profile", "cpu", "--check"]) == 0
    assert main(["freeze", "--profile", "cpu", "--set", "train.lr=1e-4", "--set", "train.epochs=6", "--check"]) == 0
    assert main(["freeze", "--profile", "cpu", "--set", "train.epochs=6", "--check"]) == 1
    capsys.readouterr()
    f = freeze_folder / seal.FREEZE_FILE
    f.write_text(f.read_text().replace("reason =", "why ="))
    assert main(["freeze", "--profile", "cpu", "--check"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{seal.FREEZE_FILE}:" in err and "unknown field 'why'" in err
