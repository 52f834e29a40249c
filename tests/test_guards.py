"""Bad input stops early with one line: empty stage inputs, and parallel stages in unguarded scripts."""
import os
import subprocess
import sys
import textwrap

import pandas as pd
import pytest

from pharl_lib import load_config, pipeline
from pharl_lib.guards import EmptyStageInput, inside_main_guard, require


def test_require_names_stage_and_report(tmp_path):
    require("labels", 3, "no windows")                        # something to work on: nothing happens
    with pytest.raises(EmptyStageInput, match=r"^labels: no windows; see .*report\.csv$"):
        require("labels", 0, "no windows", tmp_path / "report.csv")


def test_inside_main_guard():
    src = textwrap.dedent("""\
        import x
        x.run()
        if __name__ == "__main__":
            x.run()
        if "__main__" == __name__:
            x.run()
        if __name__ != "__main__":
            x.run()
        """)
    assert [inside_main_guard(src, n) for n in (2, 4, 6, 8)] == [False, True, True, False]


def _run_script(tmp_path, body: str) -> subprocess.CompletedProcess:
    script = tmp_path / "user_script.py"
    script.write_text(textwrap.dedent(body))
    env = {**os.environ, "PHARL_ARTIFACTS": str(tmp_path / "artifacts")}
    env.pop("PHARL_PROFILE", None)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env=env)


def test_unguarded_script_gets_one_line_not_a_multiprocessing_traceback(tmp_path):
    res = _run_script(tmp_path, """\
        from pharl_lib import load_config
        from pharl_lib.simfall.generate import generate_simfall

        cfg = load_config("smoke", sets=['simfall.counts={"le2i": [2, 0]}', "simfall.workers=2"])
        generate_simfall(cfg, progress=False)
        """)
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("pharl_lib.guards.MainGuardMissing: the SimFall generator runs in worker processes")
    assert "user_script.py" in last and "(line 5)" in last and 'if __name__ == "__main__":' in last
    assert "simfall.workers = 1" in last
    assert "bootstrapping phase" not in res.stderr and "BrokenProcessPool" not in res.stderr
    assert not (tmp_path / "artifacts" / "simfall").exists() or not any((tmp_path / "artifacts").rglob("*.mp4"))


def test_guarded_script_passes_the_check(tmp_path):
    res = _run_script(tmp_path, """\
        from pharl_lib.guards import check_main_guard


        def main():
            check_main_guard("the contacts stage", "physics.workers")
            print("ok")


        if __name__ == "__main__":
            main()
        """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_an_empty_index_stops_the_labels_stage_before_any_work(artifacts, monkeypatch, tmp_path):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    monkeypatch.setattr(pipeline.stages, "contacts", lambda *a, **k: pytest.fail("contacts ran on no windows"))
    cfg = load_config("smoke")
    empty = pd.DataFrame(columns=["traj_id", "dataset", "subject", "video", "fps", "n_frames", "width",
                                  "height", "fall", "fall_start", "fall_end", "split", "meta", "head_contact"])
    empty.attrs["benchmark_dir"] = str(tmp_path / "benchmark" / "k")
    with pytest.raises(EmptyStageInput, match=r"^windows: the trajectory index has no trajectories; "
                                              r"see .*benchmark/k/index\.csv$"):
        pipeline.labels(cfg, index=empty, progress=False)


def test_contacts_stage_stops_when_every_trajectory_fails(artifacts, monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    cfg = load_config("smoke", sets=["physics.workers=1"])
    index = pd.DataFrame({"traj_id": ["a", "b"]})
    win = pd.DataFrame({"traj_id": ["a", "a", "b"], "t0": [0, 5, 0], "t1": [10, 15, 10]})
    mdir = artifacts / "motion-stub"
    mdir.mkdir(parents=True)
    for t in ("a", "b"):
        (mdir / f"{t}.npz").write_bytes(b"not a motion file")
    monkeypatch.setattr(pipeline.stages, "motion", lambda cfg, index: mdir)
    monkeypatch.setattr(pipeline.stages, "contacts_dir", lambda cfg, index: artifacts / "contacts" / "k")
    (artifacts / "contacts" / "k").mkdir(parents=True)
    with pytest.raises(EmptyStageInput, match=r"^contacts: all 2 trajectories failed to simulate; see .*"
                                              r"contacts/k/report\.csv$"):
        pipeline.contacts(cfg, index, win, progress=False)
    rep = pd.read_csv(artifacts / "contacts" / "k" / "report.csv")
    assert sorted(rep["traj_id"]) == ["a", "b"]
