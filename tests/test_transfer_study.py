"""The transfer study's stage 3: the kept renders are the `cpu` profile itself, each neighbour moves one lever,
every row trains at 3 seeds at PHARL's chosen cell of the tuning grid (one at the shared schedule), and the
seed summary is the seed mean with the intervals of the scorecard's own seed-mean bootstrap."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.config import load_config
from pharl_lib.evaluation import sim_to_real as S
from pharl_lib.pipeline import schedules
from pharl_lib.studies import transfer

SECTIONS = ("simfall", "data", "windows", "clips", "motion", "physics", "evaluation", "train")


def test_stage_three_is_the_profile_and_one_lever_at_a_time_at_pharls_cell(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    cpu = load_config("cpu")
    cell = schedules.chosen_overrides(profile="cpu")["pharl"]
    at_cell = schedules.at_best(cpu, "pharl", {"pharl": cell})
    jobs = transfer.jobs(stages=(3,))
    assert len(jobs) == (len(transfer.CONFIRM) + len(transfer.FINETUNE_CONFIRM)) * len(transfer.CONFIRM_SEEDS)
    assert {j[1] for j in jobs} - {"3 seeds"} == set(transfer.FINETUNE_LEVERS)
    assert [j[6] for j in jobs] == sorted(j[6] for j in jobs)                    # seed-major
    assert not transfer.jobs(stages=(1, 2))[0][2].startswith("kept")            # the old table keeps its rows
    by_variant = {j[2]: j for j in jobs}
    shared, kept = (next(v for v in by_variant if v.startswith(p)) for p in
                    ("kept renders, shared schedule", "kept renders, at"))
    for variant, want in ((shared, cpu), (kept, at_cell)):
        cfg = transfer.row_config(by_variant[variant][3])
        for sec in SECTIONS:                                    # the same runs as make paper's (cached)
            assert cfg.section_hash(sec) == want.section_hash(sec), (variant, sec)
    base = transfer.row_config(by_variant[kept][3])
    for variant, job in by_variant.items():
        if variant in (shared, kept):
            continue
        cfg = transfer.row_config(job[3])
        if job[1] in transfer.FINETUNE_LEVERS:                 # meets the real clips from the kept run at the cell
            assert all(cfg.section_hash(sec) == base.section_hash(sec) for sec in SECTIONS), variant
            continue
        moved = [sec for sec in SECTIONS if cfg.section_hash(sec) != base.section_hash(sec)]
        assert len(moved) == 1, (variant, moved)                              # one lever each
        assert cfg.train.lr == cell["train"]["lr"] and cfg.train.epochs == cell["train"]["epochs"]


def test_seed_summary_is_the_seed_mean_with_the_scorecards_intervals():
    gen = np.random.default_rng(0)
    lab = pd.DataFrame({"window_id": [f"w{i}" for i in range(40)], "traj_id": [f"c{i // 5}" for i in range(40)],
                        "subject": [str(i // 10) for i in range(40)], "fall": [i // 5 % 2 == 0 for i in range(40)],
                        "union": [(i % 5) // 2 for i in range(40)]})
    z = np.stack([lab.union + gen.normal(0, s, 40) for s in (0.3, 0.6, 0.9)])[..., None]   # (3 seeds, N, 1)
    rs = [S.real_scores(f"pharl/{k}", z[k], lab, np.ones(1))[0] for k in range(3)]
    cards = [S.scorecard(r, 50, 0) for r in rs]
    df = pd.DataFrame([{"variant": "v", "method": "pharl", "seed": k, "status": "done", "sim_rho": 0.1 * k,
                        "real_rho_own": cards[k]["rho_own"]["value"]} for k in range(3)]
                      + [{"variant": "w", "method": "pharl", "seed": 0, "status": "failed"}])
    out = transfer.seed_summary(df, {("v", "pharl"): rs}, n_boot=50)
    assert list(out.variant) == ["v"]                          # a row without all its seeds scored is left out
    ref = S.seed_mean_bootstrap(rs, 50, 0)
    row = out.iloc[0]
    assert row.seeds == 3 and row.sim_rho == pytest.approx(0.1)
    assert row.real_rho_own == pytest.approx(np.mean([c["rho_own"]["value"] for c in cards]))
    assert (row.real_rho_own_lo, row.real_rho_own_hi) == (ref["rho_own"]["lo"], ref["rho_own"]["hi"])
    assert row.real_rho_own_lo < row.real_rho_own < row.real_rho_own_hi
