"""Readers of Le2i, URFD, CAUCAFall, GMDCSA-24 against format-faithful fixtures and the real files."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from fixtures_datasets import make_caucafall, make_gmdcsa24, make_le2i, make_urfd
from pharl_lib.data.readers import INDEX_COLUMNS, REPORT_COLUMNS, LayoutError, read_dataset, table1
from pharl_lib.data.readers.gmdcsa24 import parse_classes
from pharl_lib.data.readers.le2i import parse_annotation
from pharl_lib.data.readers.urfd import parse_features_csv, sequence_labels


def _check_frames(idx, rep):
    assert list(idx.columns) == INDEX_COLUMNS
    assert list(rep.columns) == REPORT_COLUMNS
    assert set(rep["action"]) <= {"skipped", "repaired", "assumed"}
    assert idx["traj_id"].is_unique
    assert (idx["split"] == "").all()
    for v in idx["video"]:
        assert not v.startswith("/")
    for m in idx["meta"]:
        json.loads(m)
    k = idx["fall_start"].notna()
    assert (idx.loc[k, "fall"]).all()
    assert (idx.loc[k, "fall_start"] < idx.loc[k, "fall_end"]).all()
    assert (idx.loc[k, "fall_end"] <= idx.loc[k, "n_frames"]).all()


def _reasons(rep, file_part):
    return " | ".join(rep.loc[rep["file"].str.contains(file_part, regex=False), "reason"])


# ------------------------------------------------------------------------------------------------ Le2i
@pytest.mark.parametrize("doubled", [True, False])
def test_le2i_layouts_and_quirks(tmp_path, doubled):
    root = make_le2i(tmp_path / "le2i", doubled=doubled)
    idx, rep = read_dataset("le2i", root)
    _check_frames(idx, rep)
    by = idx.set_index("traj_id")
    # (scene, N) keys: video (1) exists in two scenes
    assert {"le2i-Coffee_room_01-video_(1)", "le2i-Home_01-video_(1)"} <= set(by.index)
    assert by.loc["le2i-Coffee_room_01-video_(1)", "fall"]
    assert (by.loc["le2i-Coffee_room_01-video_(1)", ["fall_start", "fall_end"]].tolist() == [4, 12])  # 5..12 1-based
    assert not by.loc["le2i-Coffee_room_01-video_(2)", "fall"]                       # 0/0 header
    m3 = json.loads(by.loc["le2i-Coffee_room_01-video_(3)", "meta"])
    assert not by.loc["le2i-Coffee_room_01-video_(3)", "fall"] and m3["label"] == "unknown"   # header-less
    assert by.loc["le2i-Coffee_room_02-video_(49)", "fall"]                          # Annotations_files, CRLF
    assert by.loc["le2i-Coffee_room_01-video_(6)", "fall_end"] == 20                # clipped to the video
    assert by.loc["le2i-Coffee_room_01-video_(8)", "n_frames"] < 30                 # truncated: decoded count
    assert "le2i-Lecture_room-video_(1)" in by.index and "le2i-Office-video_(1)" in by.index
    assert json.loads(by.loc["le2i-Office-video_(1)", "meta"])["label"] == "unannotated"
    assert "le2i-Coffee_room_01-video_(4)" not in by.index                          # corrupt
    assert "unreadable video" in _reasons(rep, "video (4).avi")
    assert "truncated" in _reasons(rep, "video (8).avi")
    assert "orphan" in _reasons(rep, "video (7).txt")
    assert "duplicate" in _reasons(rep, "video (1) (1).avi")
    assert "no header" in _reasons(rep, "video (3).txt")
    assert "malformed row" in _reasons(rep, "video (1).txt")
    assert "annotation file missing" in _reasons(rep, "Home_01")
    assert "unknown layout" in _reasons(rep, "Misc/clip.avi")
    if doubled:
        assert by.loc["le2i-Lecture_room-video_(1)", "video"] == "Lecture_room/Lecture room/video (1).avi"


def test_le2i_paper_counting(tmp_path):
    root = make_le2i(tmp_path / "le2i")
    idx, _ = read_dataset("le2i", root, counting="paper")
    annotated = idx["traj_id"].str.contains("Coffee|Home")
    assert idx.loc[annotated, "fall"].all() and not idx.loc[~annotated, "fall"].any()
    t = table1(idx, "paper")
    assert t.loc[0, "total"] == len(idx) and t.loc[0, "counting"] == "paper"


def test_le2i_annotation_grammar():
    assert parse_annotation("48\n80\n1,1,0,0,0,0\n")["kind"] == "fall"
    assert parse_annotation("0\n0\n")["kind"] == "nofall"
    assert parse_annotation("1,1,72,58,132,170\n")["kind"] == "headerless"
    assert parse_annotation("30\n1,1,0,0,0,0")["kind"] == "malformed"
    assert parse_annotation("9\n3\n")["kind"] == "malformed"
    assert parse_annotation("")["kind"] == "empty"
    p = parse_annotation("\r\n5\r\n7\r\n1,1,0,0,0,0\r\nxx\r\n")
    assert (p["start"], p["end"], p["rows"], p["bad_rows"]) == (5, 7, 1, [5])


def test_unknown_layout_lists_tried(tmp_path):
    (tmp_path / "x" / "y").mkdir(parents=True)
    for name in ("le2i", "urfd", "caucafall", "gmdcsa24"):
        with pytest.raises(LayoutError, match="tried"):
            read_dataset(name, tmp_path / "x")
    with pytest.raises(LayoutError):
        read_dataset("le2i", tmp_path / "missing")
    with pytest.raises(ValueError, match="unknown dataset"):
        read_dataset("nope", tmp_path)


# ------------------------------------------------------------------------------------------------ URFD
def test_urfd_fixture(tmp_path):
    root = make_urfd(tmp_path / "urfd")
    idx, rep = read_dataset("urfd", root)
    _check_frames(idx, rep)
    by = idx.set_index("traj_id")
    assert set(by.index) == {"urfd-fall-01-cam0", "urfd-fall-01-cam1", "urfd-fall-02-cam0", "urfd-adl-01-cam0",
                             "urfd-adl-02-cam0"}
    assert by.loc["urfd-fall-01-cam0", ["fall_start", "fall_end"]].tolist() == [4, 34]   # 0-run 5..34
    m = json.loads(by.loc["urfd-fall-01-cam0", "meta"])
    assert m["lying_start_cam0_1based"] == 35 and m["rgb_box"] == [32, 0, 32, 24]
    assert m["data_csv"] == "fall-01-data.csv"
    assert json.loads(by.loc["urfd-fall-01-cam1", "meta"])["camera"] == "cam1"
    assert abs(int(by.loc["urfd-fall-01-cam1", "fall_start"]) - 4) <= 1                  # mapped by time
    assert not by.loc["urfd-adl-01-cam0", "fall"]                                       # lying in an ADL: no-fall
    assert json.loads(by.loc["urfd-adl-01-cam0", "meta"])["has_lying"]
    assert "missing video" in _reasons(rep, "fall-02-cam1.mp4")
    assert "unreadable" in _reasons(rep, "fall-03-cam0.mp4")
    assert "duplicate" in _reasons(rep, "adl-01-cam0 (1).mp4")
    assert "duplicate" in _reasons(rep, "fall-01-data (1).csv")
    assert "malformed row" in _reasons(rep, "urfall-cam0-adls.csv")


def test_urfd_real_label_csvs(shared_data, tmp_path):
    falls = parse_features_csv(shared_data / "urfd" / "urfall-cam0-falls.csv")
    adls = parse_features_csv(shared_data / "urfd" / "urfall-cam0-adls.csv")          # CRLF
    assert len(falls) == 2995 and len(adls) == 8549
    lf, la = sequence_labels(falls), sequence_labels(adls)
    assert len(lf) == 30 and len(la) == 40
    assert lf["fall-01"]["falling"] == [83, 112] and lf["fall-01"]["lying_start"] == 113
    assert all(v["falling"][1] - v["falling"][0] + 1 == 30 for v in lf.values())
    assert sum(v["has_lying"] for v in la.values()) == 16
    assert max(v["first_frame"] for v in la.values()) > 1
    assert la["adl-01"]["gaps"] > 0
    # the real CSVs with fixture videos: labels come from the real files
    root = make_urfd(tmp_path / "urfd")
    for name in ("urfall-cam0-falls.csv", "urfall-cam0-adls.csv", "fall-01-data.csv"):
        shutil.copy(shared_data / "urfd" / name, root / name)
    idx, rep = read_dataset("urfd", root)
    by = idx.set_index("traj_id")
    assert by.loc["urfd-fall-01-cam0", "fall_start"] == 82 and by.loc["urfd-fall-01-cam0", "fall_end"] == 40
    # fixture video has 40 frames; the real run ends at 112 -> clipped and reported
    assert "clipped" in _reasons(rep, "fall-01-cam0.mp4")
    # real folder: no videos there, every expected trajectory reported missing, nothing crashes
    idx2, rep2 = read_dataset("urfd", shared_data / "urfd")
    assert len(idx2) == 0 and (rep2["reason"] == "missing video").sum() == 100


# ------------------------------------------------------------------------------------------------ CAUCAFall
def test_caucafall_fixture(tmp_path):
    root = make_caucafall(tmp_path / "cauca")
    idx, rep = read_dataset("caucafall", root)
    _check_frames(idx, rep)
    assert idx["traj_id"].tolist() == sorted(idx["traj_id"])
    by = idx.set_index("traj_id")
    assert set(by["subject"]) == {"S1", "S2", "S10"}
    assert by.loc["caucafall-S1-Fall_backwards", ["fall_start", "fall_end"]].tolist() == [12, 20]
    m = json.loads(by.loc["caucafall-S1-Fall_backwards", "meta"])
    assert m["n_labels"] == 21 and m["labels_minus_frames"] == 1                      # AVI one frame shorter
    assert by.loc["caucafall-S2-Fall_backwards", "fall_start"] == 9                    # '- copia' png ignored
    assert not by.loc["caucafall-S2-Hop", "fall"]                                      # 'a.txt' label read
    assert json.loads(by.loc["caucafall-S2-Hop", "meta"])["n_labels"] == 16
    assert by.loc["caucafall-S10-Fall_left", ["fall_start", "fall_end"]].tolist() == [10, 14]
    assert "2 trailing labels dropped" in _reasons(rep, "Subject.2/Fall backwards")
    assert "malformed label" in _reasons(rep, "Subject.10/Fall left")
    assert "no AVI" in _reasons(rep, "Subject.10/Sit down")
    assert "unreadable" in _reasons(rep, "WalkS10.avi")


# ------------------------------------------------------------------------------------------------ GMDCSA-24
def test_gmdcsa_classes_grammar():
    items, notes = parse_classes(" Falling (SW)[2.1 to 5]; Walking[0 to 2]")
    assert items == [{"label": "Falling", "direction": "SW", "intervals": [[2.1, 5.0]]},
                     {"label": "Walking", "direction": None, "intervals": [[0.0, 2.0]]}] and not notes
    cases = {
        "Falling (SW)[1.8 to 5]:; Walking[0 to 1.8]": ("stray ':'", [[1.8, 5.0]]),
        "Falling (BW[5.9 to 10]; Walking[0 to 1.3]": ("missing ')'", [[5.9, 10.0]]),
        "Falling (BW)[2.3 6]; Sitting[0 to 2]": ("missing 'to'", [[2.3, 6.0]]),
        "Falling (FW); Sitting[0 to 1.7]": ("without an interval", []),
        "Falling (BW) [0.3 to 5]; Standing [0 to 0.2]": (None, [[0.3, 5.0]]),
        "Falling (SW) [ 2.8 to 6]; Sitting [0 to 2.9]": (None, [[2.8, 6.0]]),
    }
    for text, (note, ivs) in cases.items():
        items, notes = parse_classes(text)
        assert items[0]["intervals"] == ivs, text
        assert (note is None and not notes) or any(note in n for n in notes), (text, notes)
    items, notes = parse_classes("Sitting[9.7 to 3]; Standing[0 to 0.5; 4.2 to 6.5]")
    assert items[0]["intervals"] == [] and items[1]["intervals"] == [[0.0, 0.5], [4.2, 6.5]]
    assert any("start > end" in n for n in notes)
    items, notes = parse_classes("Sitting[9.2 to 10]; Standing[2.4 to 3.6; 6.6 to 7.9; "
                                 "Walking[3.6 to 5.2; 7.9 to 9.2] ")
    assert [i["label"] for i in items] == ["Sitting", "Standing", "Walking"]
    assert items[1]["intervals"] == [[2.4, 3.6], [6.6, 7.9]] and any("missing ']'" in n for n in notes)
    items, _ = parse_classes("Reading; Sitting[0.8 to 8.1]")
    assert items[0] == {"label": "Reading", "direction": None, "intervals": []}
    from pharl_lib.data.readers.gmdcsa24 import fall_items
    items, _ = parse_classes("Falling (BW)[2 to 4]; Falling (SW)[4 to 11]; Walking[0 to 1.8]")   # S2/Fall 10
    got = [(i["direction"], i["intervals"]) for i in fall_items(items)]
    assert got == [("BW", [[2.0, 4.0]]), ("SW", [[4.0, 11.0]])]
    items, _ = parse_classes("Fall (FW)[0 to 3]")
    assert items[0]["label"] == "Fall" and items[0]["direction"] == "FW"


def test_gmdcsa_fixture(tmp_path):
    root = make_gmdcsa24(tmp_path / "gmdcsa")
    idx, rep = read_dataset("gmdcsa24", root)
    _check_frames(idx, rep)
    by = idx.set_index("traj_id")
    assert by.loc["gmdcsa24-Subject_1-Fall-01", "fall_start"] == 12                  # 0.4 s at 30 fps
    assert by.loc["gmdcsa24-Subject_1-Fall-02", "fall_start"] == 15                  # missing ')'
    assert pd.isna(by.loc["gmdcsa24-Subject_1-Fall-05", "fall_start"])               # no interval
    assert by.loc["gmdcsa24-Subject_1-Fall-06", "fall_start"] == 18                  # '[ 0.6 to 1]'
    assert "gmdcsa24-Subject_1-Fall-04" not in by.index                              # corrupt
    assert not by.loc["gmdcsa24-Subject_1-ADL-05", "fall"]                           # not in the CSV
    assert set(by["subject"]) == {"S1", "S2"}
    assert "missing video" in _reasons(rep, "Fall/03.mp4")
    assert "unreadable" in _reasons(rep, "Fall/04.mp4")
    assert "duplicate" in _reasons(rep, "02 (1).mp4")
    assert "not listed" in _reasons(rep, "ADL/05.mp4")
    assert "typo" in _reasons(rep, "Subject 1/ADL.csv")


def test_gmdcsa_real(shared_data):
    root = shared_data / "gmdcsa24"
    idx, rep = read_dataset("gmdcsa24", root)
    _check_frames(idx, rep)
    assert set(idx["traj_id"]) == {"gmdcsa24-Subject_4-Fall-01", "gmdcsa24-Subject_4-Fall-02",
                                   "gmdcsa24-Subject_2-ADL-23", "gmdcsa24-Subject_3-ADL-19"}
    t = table1(idx)
    assert t.loc[0, ["total", "fall", "no_fall"]].tolist() == [4, 2, 2]
    # all 160 rows are parsed: the 156 clips that are not here are reported missing
    missing = rep[rep["reason"].str.startswith("missing video")]
    assert len(missing) == 156 and (missing["action"] == "skipped").all()
    # every malformed entry of v2.1 is repaired and reported
    rr = " | ".join(rep["file"] + ": " + rep["reason"])
    for s in ["Subject 1/Fall.csv: line 6 (Fall/05): stray ':'", "Subject 2/ADL.csv: line 7 (ADL/06): Sitting: "
              "interval start > end", "Subject 2/Fall.csv: line 12 (Fall/11): Falling: missing ')'",
              "line 20 (Fall/19): Eating: missing 'to'", "line 10 (Fall/09): Falling: missing 'to'",
              "Subject 3/ADL.csv: line 5 (ADL/04): Standing: missing ']'", "line 13 (ADL/12): Reading: item without",
              "line 16 (Fall/15): Falling: item without", "line 5 (ADL/04): Length '70'",
              "Subject 3/Fall.csv: line 2 (Fall/01): label 'Fall'"]:
        assert s in rr, s
    by = idx.set_index("traj_id")
    # variable frame rate: the night clips run at ~15 fps, the day clips at ~30; fps is measured
    assert 14 < by.loc["gmdcsa24-Subject_2-ADL-23", "fps"] < 16
    assert 29 < by.loc["gmdcsa24-Subject_4-Fall-01", "fps"] < 31
    assert json.loads(by.loc["gmdcsa24-Subject_2-ADL-23", "meta"])["vfr"]
    # S4/Fall 01: Falling (SW)[1.8 to 4] -> frames by decoded timestamps, not t * 30
    from pharl_lib.video import read_video
    _, ts = read_video(root / "Subject 4" / "Fall" / "01.mp4", size=(16, 12))
    fs = int(by.loc["gmdcsa24-Subject_4-Fall-01", "fall_start"])
    assert ts[fs] - ts[0] >= 1.8 - 1e-6 and ts[fs - 1] - ts[0] < 1.8
    assert all(by["width"] == 640) and all(by["height"] == 480)
    assert np.isfinite(by["fps"]).all()


def test_gmdcsa_older_versions(tmp_path):
    from fixtures_datasets import video
    root = tmp_path / "g"
    (root / "Subject 1" / "Fall").mkdir(parents=True)
    (root / "Subject 1" / "Fall.csv").write_text("File Name,Length (seconds),Time of Recording,Attire,Description\n"
                                                 "01.mp4,01,Day,Shirt,Falling forward\n")
    video(root / "Subject 1" / "Fall" / "01.mp4", 30, 30)
    (root / "Actor 2" / "ADL").mkdir(parents=True)
    (root / "Actor 2" / "ADL.csv").write_text("File Name,Length,Description\n01.mp4,06 sec,Walking\n")
    video(root / "Actor 2" / "ADL" / "01.mp4", 30, 30)
    idx, rep = read_dataset("gmdcsa24", root)
    assert idx["traj_id"].tolist() == ["gmdcsa24-Subject_1-Fall-01", "gmdcsa24-Subject_2-ADL-01"]
    assert idx["fall"].tolist() == [True, False] and idx["fall_start"].isna().all()
    assert "no 'Classes' column" in " ".join(rep["reason"]) and "Actor" in " ".join(rep["reason"])


def test_caucafall_numbering_gap(tmp_path):
    root = make_caucafall(tmp_path / "c")
    d = root / "Dataset CAUCAFall" / "CAUCAFall" / "Subject.1" / "Walk"
    (d / "cams100005.txt").unlink()
    (d / "cams100005.png").unlink()
    idx, rep = read_dataset("caucafall", root)
    assert "gap" in _reasons(rep, "Subject.1/Walk")
    m = json.loads(idx.set_index("traj_id").loc["caucafall-S1-Walk", "meta"])
    assert m["number_gaps"] == [100005] and m["labels_minus_frames"] == 0
