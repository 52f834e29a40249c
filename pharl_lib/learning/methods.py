"""Every method the trainer knows, in one table (paper §4.3-§4.5, docs/design.md §9).

A method is a :class:`MethodSpec`: the switches of the PHARL objective, or its own ``objective`` (and
``build_extra``) from ``objectives``, ``baselines/`` or ``supervised``. :data:`METHODS` is read-only;
an ad-hoc method (a test, an experiment) is a ``MethodSpec`` passed to ``train.train_run`` directly.

- ``pharl``: L_motion with the Eq. (4) mask + lambda_phys L_physics (exact class, Eq. 6-7) +
  lambda_var L_var (VICReg hinge); stratified sampler. It trains the profile's physics settings: under the
  ``cpu`` profile that is the **``cpu`` variant**, which departs from Eq. (6): every labelled window
  anchors L_physics (``train.phys_anchors = "all"``), lambda_phys 25, no physics-weight warm-up,
  tau_p 0.1 (docs/objectives.md §7); under ``paper`` it is Eq. (6) as written.
- ``pharl-paper``: the paper's PHARL whatever the profile: the same switches with its train settings
  pinned (``train_overrides``): contact anchors only (Eq. 6), lambda_phys 1, tau_p 0.2 and the
  physics-weight warm-up over the first 10 % of the epochs (at least one; 1 of ``cpu``'s 2, 10 of the
  paper profile's 100). Table 2 shows it beside the ``cpu`` variant.
- ``pharl-binary``: the same with Head and Trunk grouped as one class in L_physics.
- ``pharl-window`` / ``pharl-continuation`` / ``pharl-trajectory``: full PHARL trained on one label mode
  (window-only, continuation-only, trajectory-level "no denoising"): the paper's Table 3 ablations
  (every run is still scored against the fixed targets of ``pipeline.EVAL_TARGETS``).
- ``vanilla``: L_motion alone (Eq. 1: no mask), no physics, no L_var; plain sampler.
- the §4.3 baselines (``baselines/``): ``vanilla-out`` (Eq. 1 in SupCon's L_out form), ``hnm``, ``bt``,
  ``simsiam``, ``cd``, ``mgc``. ``bank=False`` methods keep no memory bank; ``phase_view=True`` (SimSiam)
  adds a third view per anchor from the same trajectory's temporal-phase bucket (``phase.py``).
- reference rows that bound the scale, never one of the paper's methods: ``random`` (the untrained
  encoder), ``supervised`` (its loss and head in ``supervised.py``), and ``pharl-gt``: PHARL on SimFall's ground-truth labels (what label noise costs).
- the control row ``vanilla-var`` (``reference=True``, kept apart like the references): ``vanilla`` plus
  PHARL's variance term, applied exactly as PHARL applies it (``var_on`` and ``lambda_var`` from the
  config); it differs from ``pharl`` only in the physics switches (mask, physics term, stratified
  sampler), so ``pharl`` - ``vanilla-var`` is what the physics adds, and ``vanilla-var`` - ``vanilla``
  is what the variance term adds.

A spec's fields enter the run hash (``train.run_hash`` through :meth:`MethodSpec.describe`), so changing
one, or renaming an objective function, retrains that method. The fields added after the first runs
(``head``, ``momentum``, ``train_overrides``) are described only when set, and a spec that sets one has
its runs in a folder of their own (``train.method_view`` writes its digest to ``train.spec_key``), so
the other methods' runs keep their keys.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

from ..config import TrainConfig
from .baselines import HNM, BarlowTwins, ContrastiveDisentangling, MultiGrainedContrast, SimSiam
from .baselines.heads import HEADS
from .supervised import build_classifier, supervised_objective

TRAIN_FIELDS = frozenset(f.name for f in dataclasses.fields(TrainConfig))


@dataclass(frozen=True)
class EpochShare:
    """A train setting given as a share of the run's epochs: ``max(minimum, ceil(share * epochs))``
    (a value of :attr:`MethodSpec.train_overrides` that follows the profile's epoch count)."""

    share: float
    minimum: int = 1

    def __call__(self, tcfg) -> int:
        return max(int(self.minimum), int(math.ceil(self.share * tcfg.epochs - 1e-9)))


@dataclass(frozen=True)
class MethodSpec:
    """What a method switches on.

    ``objective`` (optional) replaces the PHARL objective. It is called with keyword arguments ``z``,
    ``p`` (2B, D) and ``h`` (2B, C) (normalised / pre-normalisation projections / backbone features of
    view 1 then view 2), ``traj``, ``label``, ``window`` (2B,), ``bank`` (:class:`Candidates`),
    ``tcfg``, ``lambda_phys``, ``spec``, ``extra`` and ``epoch`` (accept ``**_`` for forward
    compatibility), and returns ``(total, terms: dict[str, Tensor], stats: dict[str, int])``.
    ``build_extra(tcfg, model) -> nn.Module`` (optional) builds extra trained modules (e.g. a SimSiam
    predictor): optimised with the encoder, saved as ``extra`` in every checkpoint. With
    ``phase_view`` the rows are 3B (view 1, view 2, the phase-bucket partner's view); with
    ``bank=False`` the bank has no slots. An ``objective`` with a ``validate(spec)`` method is asked to
    refuse incompatible options when the spec is built (``baselines.common.Baseline.validate``).

    Three trainer hooks (``learning/train.py``, ``learning/step.py``): ``head`` names the method's own
    projection head (``baselines.heads.HEADS``) in place of the shared two-layer MLP; the encoder's
    ``z = normalise(head(h))`` is still what evaluation scores. ``momentum > 0`` keeps an EMA copy of the
    encoder (updated after every optimiser step, ``theta_k <- m theta_k + (1 - m) theta_q``) whose
    embeddings of the batch's views are the keys: what the bank holds, and the ``keys`` argument of the
    objective. ``train_overrides`` pins train settings (field -> value, or an :class:`EpochShare`) that
    the method's runs take whatever the profile says; its run key sees them too (``train.method_view``).
    """

    name: str
    mask: bool = False          # Eq. (4)/(5) contact denominator mask in L_motion
    physics: bool = False       # Eq. (7) L_physics
    binary: bool = False        # physics positives: Head and Trunk grouped (pharl-binary)
    stratified: bool = False    # physics-stratified sampler
    var: bool = False           # variance regulariser
    var_on: str | None = None   # "p": pre-normalisation projections; "z": sqrt(D) * z; None: cfg.train.var_on
    form: str = "sum"           # InfoNCE form: "sum" (paper) or "out" (SupCon L_out)
    objective: Callable | None = None
    build_extra: Callable | None = None
    labels: str | None = None   # the label column it trains on (None: cfg.train.label_mode)
    trains: bool = True         # False: the seeded initial weights are the checkpoint (the `random` reference)
    needs_labels: bool = False  # its own objective reads the physics labels
    reference: bool = False     # a reference row that bounds the scale, not one of the paper's methods
    bank: bool = True           # reads the shared memory bank (False: no bank is kept, e.g. SimSiam)
    phase_view: bool = False    # a third view per anchor from its temporal-phase bucket (phase.py; SimSiam)
    # added after the first runs: described (and keyed) only when set (ADDED_FIELDS)
    head: str | None = None     # its own projection head (baselines.heads.HEADS); None: the shared MLP
    momentum: float = 0.0       # EMA momentum of a key encoder (0: none); its keys fill the bank
    train_overrides: Mapping = field(default_factory=lambda: MappingProxyType({}), hash=False)   # pinned settings

    def __post_init__(self):
        """Incompatible options raise here (an objective with ``validate(spec)`` checks its own)."""
        if self.form not in ("sum", "out"):
            raise ValueError(f"method {self.name!r}: form must be 'sum' or 'out', got {self.form!r}")
        if self.head is not None and self.head not in HEADS:
            raise ValueError(f"method {self.name!r}: unknown head {self.head!r}; heads: {sorted(HEADS)}")
        if not 0.0 <= self.momentum < 1.0:
            raise ValueError(f"method {self.name!r}: momentum must be in [0, 1), got {self.momentum!r}")
        unknown = sorted(set(self.train_overrides) - TRAIN_FIELDS)
        if unknown:
            raise ValueError(f"method {self.name!r}: train_overrides names unknown train settings {unknown}")
        object.__setattr__(self, "train_overrides", MappingProxyType(dict(self.train_overrides)))
        if self.objective is not None and hasattr(self.objective, "validate"):
            self.objective.validate(self)

    @property
    def uses_labels(self) -> bool:
        return self.mask or self.physics or self.stratified or self.needs_labels

    def label_column(self, tcfg) -> str:
        """The ``windows.csv`` column this method trains on."""
        return self.labels or tcfg.label_mode

    def train_settings(self, tcfg) -> dict:
        """The train settings this method's runs take in place of ``tcfg``'s: its ``train_overrides``
        (an :class:`EpochShare` resolved against ``tcfg``), then its objective's own
        (``Baseline.train_settings``, e.g. Barlow Twins' batch size)."""
        out = {k: v(tcfg) if callable(v) else v for k, v in self.train_overrides.items()}
        if self.objective is not None and hasattr(self.objective, "train_settings"):
            out.update(self.objective.train_settings(tcfg))
        return out

    def describe(self) -> dict:
        """The spec as plain data (callables by qualified name or repr): what keys its runs. The fields of
        :data:`ADDED_FIELDS` appear only when set, so the specs that leave them keep their keys."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for k in ("objective", "build_extra"):   # a callable object (a baseline) is described by its repr
            d[k] = None if d[k] is None else getattr(d[k], "__qualname__", None) or repr(d[k])
        d["train_overrides"] = {k: repr(v) if callable(v) else v for k, v in sorted(self.train_overrides.items())}
        return {k: v for k, v in d.items() if not (k in ADDED_FIELDS and v == ADDED_FIELDS[k])}

    @property
    def uses_hooks(self) -> bool:
        """Whether the spec sets a field of :data:`ADDED_FIELDS` (its runs are keyed by :meth:`describe`)."""
        return any(k in self.describe() for k in ADDED_FIELDS)


# spec fields added after runs existed, with the value every spec had before them
ADDED_FIELDS = {"head": None, "momentum": 0.0, "train_overrides": {}}
# the paper's PHARL (Eq. 6 anchors, lambda_phys 1, tau_p 0.2, physics-weight warm-up), whatever the profile
PAPER_PHYSICS = MappingProxyType({"phys_anchors": "contact", "lambda_phys": 1.0, "tau_p": 0.2,
                                  "warmup_epochs": EpochShare(0.1)})

_PHARL = dict(mask=True, physics=True, stratified=True, var=True)
_simsiam, _cd, _mgc = SimSiam(), ContrastiveDisentangling(), MultiGrainedContrast()

METHODS: Mapping[str, MethodSpec] = MappingProxyType({spec.name: spec for spec in (
    # PHARL and its Table 3 ablations (paper §4.5)
    MethodSpec("pharl", **_PHARL, binary=False),
    MethodSpec("pharl-paper", **_PHARL, train_overrides=PAPER_PHYSICS),
    MethodSpec("pharl-binary", **_PHARL, binary=True),
    *(MethodSpec(f"pharl-{mode}", **_PHARL, labels=mode) for mode in ("window", "continuation", "trajectory")),
    # §4.3 baselines
    MethodSpec("vanilla"),
    MethodSpec("vanilla-out", form="out"),
    MethodSpec("hnm", objective=HNM(), momentum=0.99),
    MethodSpec("bt", objective=BarlowTwins(), bank=False, head="barlow-twins"),
    MethodSpec("simsiam", objective=_simsiam, build_extra=_simsiam.build_extra, bank=False, phase_view=True,
               head="simsiam"),
    MethodSpec("cd", objective=_cd, build_extra=_cd.build_extra),
    MethodSpec("mgc", objective=_mgc, build_extra=_mgc.build_extra),
    # reference rows (docs/design.md §9)
    MethodSpec("pharl-gt", **_PHARL, labels="gt_union", reference=True),
    MethodSpec("random", trains=False, reference=True),
    MethodSpec("supervised", stratified=True, needs_labels=True, objective=supervised_objective,
               build_extra=build_classifier, reference=True),
    # control row: PHARL without its physics switches (mask, L_physics, stratified sampler)
    MethodSpec("vanilla-var", var=True, reference=True),
)})


def get_method(name: str) -> MethodSpec:
    """The spec of a method of :data:`METHODS`; an unknown name raises ``KeyError`` listing them."""
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; registered: {sorted(METHODS)}")
    return METHODS[name]
