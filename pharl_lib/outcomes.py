"""The outcome vocabulary shared by every layer (paper §3.4; docs/design.md §7, §8).

* :class:`Outcome`: the three physics-derived classes as ints, ``Supported = 0 < Trunk = 1 < Head = 2``;
  ``CLASS_NAMES[c]`` is the display name of class ``c``.
* Body groups: every humanoid body belongs to one of :data:`GROUPS`; :func:`group_of` maps a body name
  (``head``, ``pelvis``, ``l_forearm``, ...) to its group. Only :data:`LABEL_GROUPS` raise a label.
* :data:`HIERARCHY`: the classes from most to least severe; :func:`outcome_of_groups` applies it to the
  set of groups whose evidence survived filtering (Head if a head contact, else Trunk if a trunk one,
  else Supported).
* :data:`LABEL_MODES`: the four window-label modes, the default first.
"""
from __future__ import annotations

from enum import IntEnum
from typing import Iterable


class Outcome(IntEnum):
    """Physics-derived contact outcome of a window or a trajectory; the value orders severity."""

    SUPPORTED = 0
    TRUNK = 1
    HEAD = 2

    @property
    def display(self) -> str:
        """"Supported", "Trunk" or "Head"."""
        return self.name.capitalize()


SUPPORTED, TRUNK, HEAD = Outcome.SUPPORTED, Outcome.TRUNK, Outcome.HEAD
CLASSES = tuple(Outcome)                                  # (SUPPORTED, TRUNK, HEAD), in value order
CLASS_NAMES = tuple(c.display for c in Outcome)           # ("Supported", "Trunk", "Head")
HIERARCHY = (HEAD, TRUNK, SUPPORTED)                      # most severe first: Head > Trunk > Supported
CONTACT_CLASSES = (TRUNK, HEAD)                           # C = 1[label in {Trunk, Head}] (paper Eq. 4)

# Body groups and the humanoid segments in each (bodies of both sides carry an ``l_`` / ``r_`` prefix).
GROUP_SEGMENTS = {"head": ("head",), "trunk": ("pelvis", "abdomen", "thorax"),
                  "arm": ("upper_arm", "forearm", "hand"), "leg": ("thigh", "shank", "foot")}
GROUPS = tuple(GROUP_SEGMENTS)                            # ("head", "trunk", "arm", "leg")
GROUP_OUTCOME = {"head": HEAD, "trunk": TRUNK, "arm": SUPPORTED, "leg": SUPPORTED}
LABEL_GROUPS = tuple(g for g in GROUPS if GROUP_OUTCOME[g] != SUPPORTED)   # ("head", "trunk")

LABEL_MODES = ("union", "window", "continuation", "trajectory")
DEFAULT_LABEL_MODE = LABEL_MODES[0]

_SEGMENT_GROUP = {s: g for g, segs in GROUP_SEGMENTS.items() for s in segs}


def group_of(body: str) -> str:
    """The group of a humanoid body name, e.g. ``"l_forearm"`` -> ``"arm"``; ValueError for an unknown one."""
    seg = body[2:] if body[:2] in ("l_", "r_") else body
    try:
        return _SEGMENT_GROUP[seg]
    except KeyError:
        raise ValueError(f"body {body!r} is in no group; groups: {GROUP_SEGMENTS}") from None


def outcome_of_groups(groups: Iterable[str]) -> Outcome:
    """The hierarchy over the groups with surviving evidence: Head if "head" is among them, else Trunk if
    "trunk" is, else Supported."""
    present = {GROUP_OUTCOME[g] for g in groups if g in GROUP_OUTCOME}
    return next((c for c in HIERARCHY if c in present), SUPPORTED)
