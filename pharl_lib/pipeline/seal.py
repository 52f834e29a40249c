"""The seal on the report world (docs/design.md §10): a freeze file naming the config it may be scored under,
and an access log with a row for every scoring of it.

- ``freeze/report_world.toml``: one ``[[declaration]]`` per freeze. Each has ``date``, ``profile``,
  ``config_hash`` (:func:`config_hash`), ``report_seed``, a one-line ``reason``, and optionally
  ``[[declaration.variant]]`` entries (``sets``, ``config_hash``): the same profile with a few ``--set``
  items, e.g. one method's tuned cell. The last declaration is in force; the earlier ones stay in the file as
  its history. :func:`read_freeze` refuses a file that does not parse, or that names an unknown field, with
  its line number. :func:`declare` appends a declaration (``python -m pharl_lib freeze``).
- ``freeze/report_world_access.csv``: :data:`ACCESS_COLUMNS`, one row per scoring (:func:`append_access`),
  appended under a lock with a single write. Earlier rows are never rewritten.

``PHARL_FREEZE`` moves the folder (the tests use a temporary one). The ``smoke`` profile is not sealed. It
draws its report world from its own seed (:data:`SMOKE_REPORT_SEED`), so no test ever draws a trajectory of
the sealed world, and its access rows go under the artifacts root, not into the committed log.
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import datetime as dt
import fcntl
import hashlib
import io
import json
import os
import re
import subprocess
import tomllib
from pathlib import Path

from .. import paths
from ..config import SECTIONS, Config, load_config
from ..errors import PharlError
from ..provenance import git_commit

# The report world's generator seed, chosen once by this rule (:func:`seeds_after`): the first 4-digit
# prime after 1000 + (sha256 of the phrase) mod 9000, skipping RESERVED_SEEDS. The smoke profile takes the
# next prime. tests/test_report_world.py recomputes both.
SEED_PHRASE = "PHARL report world: drawn once, scored only under the frozen config (issue 34)"
REPORT_WORLD_SEED = 8009
SMOKE_REPORT_SEED = 8011
# seeds other worlds use: the training world (0; 1 and 2 in tests), the development world (1000), the
# selection worlds of the studies (2000, 2001)
RESERVED_SEEDS = frozenset({0, 1, 2, 1000, 2000, 2001})
UNSEALED_PROFILES = ("smoke",)

FREEZE_FILE = "report_world.toml"
ACCESS_FILE = "report_world_access.csv"
ACCESS_COLUMNS = ["date", "commit", "profile", "config_hash", "report_seed", "methods", "purpose"]
_DECLARATION = {"date", "profile", "config_hash", "report_seed", "reason", "variant"}
_VARIANT = {"sets", "config_hash"}
# outputs that `make paper` rewrites: a tree dirty only in these still counts as its commit
_OUTPUTS = ("figures", "notebooks/*.ipynb", "docs/results.md", f"freeze/{ACCESS_FILE}")


class FreezeError(PharlError, ValueError):
    """The freeze file or the access log is missing or malformed; the message names the file and line."""


class SealRefused(PharlError, ValueError):
    """The report world may not be scored under this config (or for this method)."""


@dataclasses.dataclass(frozen=True)
class Declaration:
    """One ``[[declaration]]`` of the freeze file."""

    date: str
    profile: str
    config_hash: str
    report_seed: int
    reason: str
    variants: tuple = ()          # ((sets, config_hash), ...)
    number: int = 1               # 1 = the file's first declaration
    line: int = 0

    def frozen_hashes(self) -> tuple[str, ...]:
        return (self.config_hash, *(h for _, h in self.variants))


def seeds_after(phrase: str, n: int = 2, reserved=RESERVED_SEEDS) -> list[int]:
    """The first ``n`` 4-digit primes after ``1000 + sha256(phrase) mod 9000`` (wrapping past 9999), none
    of them in ``reserved``."""
    def prime(k: int) -> bool:
        return k > 1 and all(k % d for d in range(2, int(k ** 0.5) + 1))

    k, out = 1000 + int(hashlib.sha256(phrase.encode()).hexdigest(), 16) % 9000, []
    while len(out) < n:
        k = 1000 if k >= 9999 else k + 1
        if prime(k) and k not in reserved:
            out.append(k)
    return out


def freeze_dir() -> Path:
    """``PHARL_FREEZE``, else ``<repo>/freeze``."""
    return Path(os.environ.get("PHARL_FREEZE", paths.REPO / "freeze"))


def is_sealed(cfg: Config) -> bool:
    return cfg.profile not in UNSEALED_PROFILES


def access_log_path(cfg: Config) -> Path:
    """The committed log for a sealed profile; under the artifacts root for the smoke profile."""
    return (freeze_dir() if is_sealed(cfg) else paths.artifacts_root() / "freeze") / ACCESS_FILE


def config_hash(cfg: Config) -> str:
    """The hash the freeze file records: :meth:`Config.section_hash` of every section (:data:`SECTIONS`).
    No section can be left out, since the report world takes its counts from ``eval_world`` and its
    labelling from the rest. Left out are only what cannot change a number: the fields stage keys leave out
    (``NOT_HASHED``: workers, threads, device, ...) and the roots of datasets the config does not select."""
    c = copy.deepcopy(cfg)
    for roots in (c.data.roots, c.data.motion_roots):
        for ds in [d for d in roots if d not in c.data.datasets]:
            del roots[ds]
    return c.section_hash(*SECTIONS)


# ---------------------------------------------------------------- the freeze file

def _rel(path: Path) -> str:
    return paths.relpath(path) if Path(path).resolve().is_relative_to(paths.REPO) else str(path)


def _line_of(lines: list[str], key: str, start: int = 0, stop: int | None = None) -> int | None:
    """The 1-based line of ``key = ...`` (or a ``[key]`` / ``[[key]]`` header) within lines[start:stop]."""
    pat = re.compile(rf"""^\s*(\[\[?\s*)?(["']?){re.escape(key)}\2\s*(=|\.|\]|$)""")
    for i in range(start, len(lines) if stop is None else stop):
        if pat.match(lines[i]):
            return i + 1
    return None


def _blocks(lines: list[str]) -> list[tuple[int, int, list[int]]]:
    """Per declaration: (its header's index, the next declaration's, the indices of its variant headers)."""
    heads = [i for i, s in enumerate(lines) if re.match(r"^\s*\[\[\s*declaration\s*\]\]", s)]
    out = []
    for k, h in enumerate(heads):
        end = heads[k + 1] if k + 1 < len(heads) else len(lines)
        variant = re.compile(r"^\s*\[\[\s*declaration\.variant\s*\]\]")
        out.append((h, end, [i for i in range(h, end) if variant.match(lines[i])]))
    return out


def _check_hash(value, where: str) -> str:
    if not (isinstance(value, str) and re.fullmatch(r"[0-9a-f]{12}", value)):
        raise FreezeError(f"{where}: config_hash must be 12 hex digits, got {value!r}")
    return value


def read_freeze(path: Path | str | None = None) -> list[Declaration]:
    """Every declaration of the freeze file, oldest first. :class:`FreezeError` names the file and the line
    of the first problem: a parse error, an unknown field, a missing or malformed value."""
    path = Path(path or freeze_dir() / FREEZE_FILE)
    if not path.is_file():
        raise FreezeError(f"no freeze file {_rel(path)}: the report world stays sealed until a profile is "
                          f"declared (python -m pharl_lib freeze --profile cpu --reason \"...\")")
    text = path.read_text()
    lines = text.splitlines()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"{_rel(path)}:{m.group(1)}" if m else f"{_rel(path)}:{len(lines) or 1}"
        msg = re.sub(r" ?[(]at (line .*|end of document)[)]", "", msg)
        raise FreezeError(f"{where}: does not parse: {msg}") from None
    for key in data:
        if key != "declaration":
            raise FreezeError(f"{_rel(path)}:{_line_of(lines, key) or 1}: unknown field '{key}' "
                              f"(the file holds [[declaration]] entries only)")
    decls = data.get("declaration", [])
    if not isinstance(decls, list) or not decls:
        raise FreezeError(f"{_rel(path)}:1: no [[declaration]] entry")
    blocks = _blocks(lines)
    out = []
    for n, (d, (h, end, vheads)) in enumerate(zip(decls, blocks), 1):
        stop = vheads[0] if vheads else end
        where = lambda key: f"{_rel(path)}:{_line_of(lines, key, h + 1, stop) or h + 1}"   # noqa: E731
        for key in d:
            if key not in _DECLARATION:
                raise FreezeError(f"{where(key)}: unknown field '{key}' in declaration {n}; fields: "
                                  f"{', '.join(sorted(_DECLARATION))}")
        for key in sorted(_DECLARATION - {"variant"} - set(d)):
            raise FreezeError(f"{_rel(path)}:{h + 1}: declaration {n} has no '{key}'")
        date = d["date"]
        if isinstance(date, str):
            try:
                date = dt.date.fromisoformat(date)
            except ValueError:
                raise FreezeError(f"{where('date')}: date must be YYYY-MM-DD, got {d['date']!r}") from None
        if not isinstance(date, dt.date) or isinstance(date, dt.datetime):
            raise FreezeError(f"{where('date')}: date must be a date (YYYY-MM-DD), got {d['date']!r}")
        if d["profile"] in UNSEALED_PROFILES or not isinstance(d["profile"], str):
            raise FreezeError(f"{where('profile')}: profile {d['profile']!r} cannot be frozen")
        seed = d["report_seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0 or seed in RESERVED_SEEDS:
            raise FreezeError(f"{where('report_seed')}: report_seed must be a non-negative integer no other "
                              f"world uses (not {sorted(RESERVED_SEEDS)}), got {seed!r}")
        reason = d["reason"]
        if not isinstance(reason, str) or not reason.strip() or "\n" in reason:
            raise FreezeError(f"{where('reason')}: reason must be one non-empty line")
        variants = []
        for j, v in enumerate(d.get("variant", [])):
            vh = vheads[j] if j < len(vheads) else h
            vend = vheads[j + 1] if j + 1 < len(vheads) else end
            vwhere = lambda key: f"{_rel(path)}:{_line_of(lines, key, vh + 1, vend) or vh + 1}"   # noqa: E731
            for key in v:
                if key not in _VARIANT:
                    raise FreezeError(f"{vwhere(key)}: unknown field '{key}' in a variant of declaration {n}; "
                                      f"fields: {', '.join(sorted(_VARIANT))}")
            if set(v) != _VARIANT:
                raise FreezeError(f"{_rel(path)}:{vh + 1}: a variant needs both 'sets' and 'config_hash'")
            if not isinstance(v["sets"], list) or not all(isinstance(s, str) for s in v["sets"]):
                raise FreezeError(f"{vwhere('sets')}: sets must be a list of \"section.field=value\" strings")
            variants.append((tuple(v["sets"]), _check_hash(v["config_hash"], vwhere("config_hash"))))
        out.append(Declaration(date.isoformat(), d["profile"], _check_hash(d["config_hash"], where("config_hash")),
                               seed, reason.strip(), tuple(variants), n, h + 1))
    return out


def current_declaration(path: Path | str | None = None) -> Declaration:
    """The declaration in force: the freeze file's last."""
    return read_freeze(path)[-1]


def check_seal(cfg: Config, path: Path | str | None = None) -> Declaration:
    """The declaration in force, when it froze ``cfg`` (its hash or a variant's); else :class:`SealRefused`
    with one line naming both hashes."""
    path = Path(path or freeze_dir() / FREEZE_FILE)
    d = current_declaration(path)
    h = config_hash(cfg)
    if h not in d.frozen_hashes():
        also = f" (and {len(d.variants)} variant(s): {', '.join(x for _, x in d.variants)})" if d.variants else ""
        raise SealRefused(
            f"report world refused: this config ({cfg.profile}) hashes to {h}, but {_rel(path)} (declaration "
            f"{d.number}, {d.date}, profile {d.profile}) froze {d.config_hash}{also}; to score under this "
            f"config, re-declare: python -m pharl_lib freeze --profile {cfg.profile} --reason \"...\"")
    return d


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=True)        # a TOML basic string


def declare(profile: str, reason: str, sets=(), variants=(), date: str | None = None,
            path: Path | str | None = None) -> Declaration:
    """Append a declaration freezing ``load_config(profile, sets=sets)`` (and each variant: ``sets`` plus
    its own items) to the freeze file; the earlier declarations stay as they are. A variant that freezes no
    other config (its hash is the declaration's own or an earlier variant's) is left out. Its report seed is
    the previous declaration's, or :data:`REPORT_WORLD_SEED` for the first."""
    path = Path(path or freeze_dir() / FREEZE_FILE)
    reason = (reason or "").strip()
    if not reason or "\n" in reason:
        raise FreezeError("a declaration needs a reason: one non-empty line (--reason \"...\")")
    cfg = load_config(profile, sets=list(sets))
    if not is_sealed(cfg):
        raise FreezeError(f"the {cfg.profile} profile is not sealed; freeze cpu or paper")
    old = path.read_text() if path.is_file() else ""
    seed = read_freeze(path)[-1].report_seed if old else REPORT_WORLD_SEED
    date = date or dt.datetime.now(dt.timezone.utc).date().isoformat()
    base = config_hash(cfg)
    frozen = {base}                                # a variant freezing one of these again is left out
    block = [f"[[declaration]]", f"date = {date}", f"profile = {_toml_str(cfg.profile)}",
             f"config_hash = {_toml_str(base)}", f"report_seed = {seed}", f"reason = {_toml_str(reason)}"]
    if sets:
        block.insert(3, f"# with --set {' '.join(sets)}")
    for v in variants:
        items = [*sets, *v]
        h = config_hash(load_config(profile, sets=items))
        if h in frozen:
            continue
        frozen.add(h)
        block += ["", "[[declaration.variant]]", f"sets = [{', '.join(_toml_str(s) for s in items)}]",
                  f"config_hash = {_toml_str(h)}"]
    head = "" if old else ("# The sealed report world (docs/design.md §10; freeze/README.md). One [[declaration]]\n"
                           "# per freeze, appended by python -m pharl_lib freeze; the last one is in force.\n\n")
    text = old + ("\n" if old and not old.endswith("\n\n") else "") + head + "\n".join(block) + "\n"
    with paths.atomic_path(path) as tmp:
        tmp.write_text(text)
        decls = read_freeze(tmp)                   # never leave a file that does not read back
    return decls[-1]


# ---------------------------------------------------------------- the access log

def commit_state() -> str:
    """``git rev-parse --short HEAD``, or ``uncommitted`` when a tracked or untracked file outside the outputs
    `make paper` rewrites (:data:`_OUTPUTS`) differs from it."""
    head = git_commit()
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--", ".", *(f":(exclude){p}" for p in _OUTPUTS)],
                             cwd=paths.REPO, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return head
    return "uncommitted" if out.returncode == 0 and out.stdout.strip() else head


def _csv_line(values) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def read_access(path: Path | str) -> list[dict]:
    """The access log's rows; :class:`FreezeError` names the line of a malformed one."""
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text()
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or rows[0] != ACCESS_COLUMNS:
        raise FreezeError(f"{_rel(path)}:1: the header is not {','.join(ACCESS_COLUMNS)}")
    for i, r in enumerate(rows[1:], 2):
        if len(r) != len(ACCESS_COLUMNS):
            raise FreezeError(f"{_rel(path)}:{i}: {len(r)} fields, expected {len(ACCESS_COLUMNS)}")
    if not text.endswith("\n"):
        raise FreezeError(f"{_rel(path)}:{len(rows)}: the last row has no line end (a torn write)")
    return [dict(zip(ACCESS_COLUMNS, r)) for r in rows[1:]]


def append_access(path: Path | str, profile: str, cfg_hash: str, seed: int, methods, purpose: str) -> dict:
    """Append one row to the access log at ``path`` and return it. Under an exclusive lock the log is
    checked, then the row (with the header, for a new file) goes in with one ``write`` on a file opened for
    appending, so a row is either all there or not at all, and nothing before it is touched."""
    purpose = (purpose or "").strip()
    if not purpose or "\n" in purpose:
        raise SealRefused("a scoring of the report world needs a purpose: one non-empty line")
    row = {"date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "commit": commit_state(),
           "profile": profile, "config_hash": cfg_hash, "report_seed": str(seed), "methods": ";".join(methods),
           "purpose": purpose}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        new = os.fstat(fd).st_size == 0
        if not new:
            read_access(path)
        data = ((_csv_line(ACCESS_COLUMNS) if new else "") + _csv_line(row[c] for c in ACCESS_COLUMNS)).encode()
        if os.write(fd, data) != len(data):
            raise FreezeError(f"{_rel(path)}: a short write appending the access row")
        os.fsync(fd)
    finally:
        os.close(fd)                               # closing releases the lock
    return row
