"""The one outcome vocabulary (pharl_lib/outcomes.py): classes, hierarchy, body groups, label modes."""
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pharl_lib import outcomes as O
from pharl_lib.physics import contacts, humanoid, labels

ROOT = Path(__file__).resolve().parents[1]


def test_classes_are_ordered_ints_with_names():
    assert [int(c) for c in O.Outcome] == [0, 1, 2]
    assert O.SUPPORTED < O.TRUNK < O.HEAD
    assert O.CLASS_NAMES == ("Supported", "Trunk", "Head")
    assert [O.CLASS_NAMES[c] for c in O.HIERARCHY] == ["Head", "Trunk", "Supported"]
    # they travel as plain ints: JSON, numpy, pandas, string formatting
    assert json.dumps({"c": O.HEAD}) == '{"c": 2}' and f"{O.TRUNK}" == "1"
    assert np.where([True, False], O.HEAD, O.SUPPORTED).dtype == np.int64
    assert pd.Series([O.HEAD, O.SUPPORTED]).dtype == np.int64


def test_body_groups_cover_the_humanoid():
    assert O.GROUPS == ("head", "trunk", "arm", "leg") and O.LABEL_GROUPS == ("head", "trunk")
    assert set(humanoid.BODY_GROUP) == set(humanoid.BODIES)
    assert {b for b in humanoid.BODIES if O.group_of(b) == "trunk"} == {"pelvis", "abdomen", "thorax"}
    assert O.group_of("head") == "head" and O.group_of("r_forearm") == "arm" and O.group_of("l_foot") == "leg"
    with pytest.raises(ValueError, match="no group"):
        O.group_of("l_tail")


@pytest.mark.parametrize("groups, expect", [((), O.SUPPORTED), (("arm", "leg"), O.SUPPORTED),
                                            (("leg", "trunk"), O.TRUNK), (("trunk", "head"), O.HEAD),
                                            (("head",), O.HEAD)])
def test_hierarchy_agrees_across_layers(groups, expect):
    assert O.outcome_of_groups(groups) == expect
    recs = [{"source": "window", "boundary_frame": None, "group": g, "body": g, "t_start": 0.1, "t_end": 0.2,
             "impulse": 3.0, "impact_impulse": 3.0} for g in groups]
    assert contacts.outcome_class(recs, key="impulse") == expect
    assert labels.label_window(recs, 0.0, 1.0, t1=30) == expect


def test_label_modes_are_the_labellers_modes():
    assert O.LABEL_MODES == labels.MODES == ("union", "window", "continuation", "trajectory")
    assert O.DEFAULT_LABEL_MODE == "union"


# a second definition of the vocabulary, anywhere in the library, notebooks or benchmarks
_DUPLICATES = [r"SUPPORTED\s*,\s*TRUNK\s*,\s*HEAD\s*=", r"\(\s*\"Supported\"\s*,\s*\"Trunk\"\s*,\s*\"Head\"\s*\)",
               r"\{\s*0\s*:\s*\"Supported\"", r"\(\s*\"union\"\s*,\s*\"window\"\s*,\s*\"continuation\"",
               r"\(\s*\"head\"\s*,\s*\"trunk\"\s*,\s*\"arm\"\s*,\s*\"leg\"\s*\)"]


def test_vocabulary_is_defined_once():
    files = [p for d in ("pharl_lib", "benchmarks", "notebooks") for p in (ROOT / d).rglob("*.py")]
    hits = [f"{p.relative_to(ROOT)}: {pat}" for p in files if p.name != "outcomes.py"
            for pat in _DUPLICATES if re.search(pat, p.read_text())]
    assert not hits, hits
