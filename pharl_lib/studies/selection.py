"""What the training studies share: the selection world's seed, the labelling they were measured with, and
the nested merge of their overrides (:mod:`.levers` and :mod:`.learning` build on these; neither imports the
other)."""
from __future__ import annotations

import copy

# The selection world: a SimFall draw with its own generator seed, used only to choose settings, never for
# the numbers the artifact reports (those come from the evaluation world, ``eval_world.seed``).
SELECTION_WORLD_SEED = 2000

# The labelling both training studies were measured with: the dataclass defaults, from before the `cpu`
# profile took the label study's settings (docs/pose.md §7), pinned so that their rows stay reproducible.
STUDY_LABELLING = {"physics": {"sim_dt": 0.002, "ik_iters": 12, "ik_iters_first": 60, "head_clearance_m": 0.0}}


def deep_merge(a: dict, b: dict) -> dict:
    """A copy of ``a`` with ``b`` merged in: nested dicts merge key by key, any other value of ``b`` replaces
    ``a``'s (``b``'s values are not copied)."""
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


# The real selection set: the GMDCSA-24 clips transfer settings may be chosen on (a data root of its own,
# ``PHARL_DATA_GMDCSA24``): every clip of subjects 1, 2 and 4 in the sample, and subject 3's ADL 19. Every
# other real clip is held out, to check what was chosen here.
REAL_SELECTION_CLIPS = tuple(f"gmdcsa24-Subject_{s}-{c}" for s, c in (
    (1, "ADL-10"), (1, "ADL-16"), (1, "Fall-13"), (1, "Fall-14"), (1, "Fall-15"), (2, "ADL-23"), (2, "Fall-12"),
    (2, "Fall-13"), (2, "Fall-14"), (3, "ADL-19"), (4, "ADL-19"), (4, "Fall-01"), (4, "Fall-02"), (4, "Fall-03")))


def job_arguments(ap, what: str = "variants", only_help: str | None = None):
    """Add the training studies' shared flags to ``ap``: ``--only``, ``--part K/N``, ``--threads``, ``--collect``
    (``what`` names the study's jobs in their help). Returns ``ap``."""
    ap.add_argument("--only", default=None, help=only_help or f"run only {what} whose name contains this text")
    ap.add_argument("--part", default="0/1", type=parse_part, metavar="K/N",
                    help="run every N-th job starting at K (parallel processes)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads per process")
    ap.add_argument("--collect", action="store_true", help=f"train nothing; tabulate the finished {what}")
    return ap


def parse_part(text: str) -> tuple[int, int]:
    """``"K/N"`` -> ``(K, N)``: this process runs every N-th job starting at the K-th."""
    k, n = (int(x) for x in str(text).split("/"))
    return k, n


def failure_reason(err: BaseException) -> str:
    """The one line a study's table keeps for a failed row: the exception's type and first line, 300 characters."""
    return f"{type(err).__name__}: {err}".splitlines()[0][:300]
