"""Paper §3.3 objectives, Eq. (3)-(7), and the variance regulariser (docs/objectives.md §0, §1, §7).

Notation (M anchors in the batch, K bank slots, N = M + K candidate columns, D embedding size):

- ``z`` (M, D): L2-normalised anchor embeddings (both views of every window of the batch).
- candidates = the batch itself followed by the bank's slots; logits ``s_ik = z_i . z_k / tau``.
- A_i (``cand``): batch entries other than i itself, plus valid bank slots that are not a stale copy of
  anchor i's own window (same window id). Invalid (empty) slots are in no set at all.
- P_i^traj (``pos_traj``): candidates of the same trajectory (the other view of the same window, and
  other windows of the trajectory, in the batch or in the bank). With a positive window ``dt_pos`` (a
  documented deviation, ``train.traj_pos_dt_s``) only those whose start lies within ``dt_pos`` seconds of
  the anchor's are positives; the trajectory's farther windows stay in A_i as negatives, so a fall's
  standing and lying windows are no longer pulled together.
- M_i (``contact_mask``, Eq. 4): candidates k in A_i with C_i = 1, C_k = 1, traj(k) != traj(i), where
  C = 1[label in {Trunk, Head}]. Eq. (5) takes the motion denominator over A_i \\ M_i.
- P_i^phys (``pos_phys``, Eq. 6): candidates of another trajectory with the same exact class as a
  Trunk/Head anchor (``binary=True``: any contact class, Head and Trunk grouped, the ``pharl-binary``
  ablation). Q_i (``cross``): all cross-trajectory candidates (Eq. 7 denominator). With
  ``anchors="all"`` (a documented deviation, ``train.phys_anchors``) every labelled anchor, Supported
  too, takes the cross-trajectory windows of its own class (with ``binary``: its contact group) as
  P_i^phys; M_i (Eq. 4) stays contact-only.

Both contrastive terms use the paper's sum-inside-the-log form
``-log sum_{P} exp(s) / sum_{denominator} exp(s)`` (``form="out"`` gives SupCon's L_out as an ablation).
Anchors whose positive set is empty are skipped (not averaged in) and counted in ``n_skipped``. Bank
columns are detached, so gradients flow through the anchors and the in-batch columns only.

Labels: 0 Supported, 1 Trunk, 2 Head, -1 unknown (never a contact, never a positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ..outcomes import HEAD, SUPPORTED, TRUNK  # noqa: F401  (SUPPORTED re-exported)
NEG_INF = float("-inf")


@dataclass
class Candidates:
    """Extra candidate columns (the memory bank): K slots, all tensors indexed by slot."""

    emb: torch.Tensor      # (K, D) float, detached, L2-normalised
    traj: torch.Tensor     # (K,) long trajectory code, -1 empty
    label: torch.Tensor    # (K,) long physics label, -1 unknown/empty
    window: torch.Tensor   # (K,) long window code, -1 empty
    valid: torch.Tensor    # (K,) bool

    @staticmethod
    def empty(dim: int, device=None) -> "Candidates":
        e = torch.empty(0, dtype=torch.long, device=device)
        return Candidates(torch.empty(0, dim, device=device), e, e, e, torch.empty(0, dtype=torch.bool, device=device))


@dataclass
class Relations:
    """Boolean relation masks, each (M, N): rows anchors, columns batch then bank candidates."""

    cand: torch.Tensor           # A_i
    pos_traj: torch.Tensor       # P_i^traj
    contact_mask: torch.Tensor   # M_i (Eq. 4)
    pos_phys: torch.Tensor       # P_i^phys (Eq. 6)
    cross: torch.Tensor          # Q_i (Eq. 7)
    phys_anchor: torch.Tensor    # (M,) anchors eligible for the physics term (Trunk/Head)


@dataclass
class TermOut:
    loss: torch.Tensor   # scalar
    n_used: int          # anchors averaged in
    n_skipped: int       # eligible anchors skipped for an empty positive set


def is_contact(label: torch.Tensor) -> torch.Tensor:
    """C = 1[label in {Trunk, Head}] (bool, same shape)."""
    return (label == TRUNK) | (label == HEAD)


def build_relations(traj: torch.Tensor, label: torch.Tensor, window: torch.Tensor,
                    bank: Candidates | None = None, binary: bool = False,
                    times: torch.Tensor | None = None, dt_pos: float = 0.0, anchors: str = "contact") -> Relations:
    """Relation masks for anchors (M,) against candidates batch (M) + bank (K).

    ``traj``, ``label``, ``window``: (M,) long codes of the anchors. Built from metadata only, so call
    it before the batch is enqueued into the bank (the batch is never compared with its own copy).
    ``times`` (R,) float: each window code's start time in s (``window`` indexes it); with ``dt_pos > 0``
    a trajectory positive must start within ``dt_pos`` s of its anchor.
    """
    m = traj.shape[0]
    if bank is None:
        bank = Candidates.empty(1, traj.device)
    c_traj = torch.cat([traj, bank.traj])                                  # (N,)
    c_label = torch.cat([label, bank.label])                               # (N,)
    c_valid = torch.cat([torch.ones(m, dtype=torch.bool, device=traj.device), bank.valid])   # (N,)
    not_self = torch.ones(m, m + bank.traj.shape[0], dtype=torch.bool, device=traj.device)   # (M, N)
    not_self[:, :m].fill_diagonal_(False)
    stale = torch.zeros_like(not_self)                                     # (M, N) bank copy of own window
    stale[:, m:] = window.view(m, 1) == bank.window.view(1, -1)
    cand = not_self & c_valid.view(1, -1) & ~stale                         # A_i
    same_traj = traj.view(m, 1) == c_traj.view(1, -1)                      # (M, N)
    pos_traj = cand & same_traj
    if dt_pos > 0:
        if times is None:
            raise ValueError("dt_pos > 0 needs the windows' start times (times)")
        times = times.to(window.device)
        c_window = torch.cat([window, bank.window]).clamp(min=0)           # (N,) empty slots are not in cand
        near = (times[window].view(m, 1) - times[c_window].view(1, -1)).abs() <= dt_pos + 1e-6   # (M, N)
        pos_traj = pos_traj & near
    cross = cand & ~same_traj                                              # Q_i
    a_contact = is_contact(label)                                          # (M,)
    k_contact = is_contact(c_label)                                        # (N,)
    contact_mask = cross & a_contact.view(m, 1) & k_contact.view(1, -1)    # M_i
    if anchors == "contact":
        phys_anchor = a_contact                                            # (M,) Trunk/Head (Eq. 6)
    elif anchors == "all":
        phys_anchor = label >= 0                                           # (M,) every labelled window
    else:
        raise ValueError(f"anchors must be 'contact' or 'all', got {anchors!r}")
    if binary:                                                             # (M, N) the anchor's contact group
        same_class = (a_contact.view(m, 1) == k_contact.view(1, -1)) & (c_label >= 0).view(1, -1)
    else:
        same_class = label.view(m, 1) == c_label.view(1, -1)
    pos_phys = cross & phys_anchor.view(m, 1) & same_class                 # P_i^phys
    return Relations(cand, pos_traj, contact_mask, pos_phys, cross, phys_anchor)


def multi_positive_nce(logits: torch.Tensor, pos: torch.Tensor, denom: torch.Tensor,
                       eligible: torch.Tensor | None = None, form: str = "sum") -> TermOut:
    """Mean over anchors with a non-empty positive set of the multi-positive InfoNCE.

    ``logits``, ``pos``, ``denom``: (M, N). ``form="sum"``: -log(sum_P e^s / sum_denom e^s) (paper
    Eq. 1/5/7); ``form="out"``: -(1/|P|) sum_P (s_p - log sum_denom e^s) (SupCon L_out).
    Rows without positives are removed before the logsumexp (no -inf - -inf in the graph).
    """
    if eligible is None:
        eligible = torch.ones(logits.shape[0], dtype=torch.bool, device=logits.device)
    has_pos = pos.any(dim=1) & eligible                                    # (M,)
    n_used = int(has_pos.sum())
    n_skipped = int(eligible.sum()) - n_used
    if n_used == 0:
        return TermOut(logits.sum() * 0.0, 0, n_skipped)
    lg, ps, dn = logits[has_pos], pos[has_pos], denom[has_pos] | pos[has_pos]   # (U, N)
    lse_den = torch.logsumexp(lg.masked_fill(~dn, NEG_INF), dim=1)       # (U,)
    if form == "sum":
        per = lse_den - torch.logsumexp(lg.masked_fill(~ps, NEG_INF), dim=1)
    elif form == "out":
        per = -((lg - lse_den.view(-1, 1)) * ps).sum(1) / ps.sum(1)
    else:
        raise ValueError(f"unknown InfoNCE form {form!r} (expected 'sum' or 'out')")
    return TermOut(per.mean(), n_used, n_skipped)


def similarity(z: torch.Tensor, bank: Candidates | None = None) -> torch.Tensor:
    """Cosine similarities (M, N) of the anchors with batch + (detached) bank candidates."""
    cols = z if bank is None or bank.emb.shape[0] == 0 else torch.cat([z, bank.emb.detach()], 0)   # (N, D)
    return z @ cols.T                                                      # (M, N)


def motion_loss(z, traj, label, window, bank: Candidates | None = None, tau: float = 0.2,
                mask: bool = True, form: str = "sum", rel: Relations | None = None,
                sim: torch.Tensor | None = None) -> TermOut:
    """L_motion: Eq. (5) with the contact mask M_i (``mask=True``, PHARL) or Eq. (1) (``mask=False``)."""
    rel = rel or build_relations(traj, label, window, bank)
    sim = similarity(z, bank) if sim is None else sim
    denom = rel.cand & ~rel.contact_mask if mask else rel.cand
    return multi_positive_nce(sim / tau, rel.pos_traj, denom, form=form)


def physics_loss(z, traj, label, window, bank: Candidates | None = None, tau_p: float = 0.2,
                 binary: bool = False, form: str = "sum", rel: Relations | None = None,
                 sim: torch.Tensor | None = None, anchors: str = "contact") -> TermOut:
    """L_physics, Eq. (7): Trunk/Head anchors (``anchors="all"``: every labelled one), exact-class (or
    binary) cross-trajectory positives over Q_i."""
    rel = rel or build_relations(traj, label, window, bank, binary=binary, anchors=anchors)
    sim = similarity(z, bank) if sim is None else sim
    return multi_positive_nce(sim / tau_p, rel.pos_phys, rel.cross, eligible=rel.phys_anchor, form=form)


def physics_chance(traj, label, window, bank: Candidates | None = None, binary: bool = False,
                   form: str = "sum", rel: Relations | None = None, anchors: str = "contact") -> TermOut:
    """The chance value of L_physics (Eq. 7) on one batch: its value when every similarity s_ik of an
    anchor to its candidates is the same, i.e. for an embedding that carries no information about the
    physics class (a constant embedding; any class-independent one equals it to first order).

    Then exp(s / tau_p) cancels and anchor i (Trunk/Head with P_i non-empty, the anchors the term averages)
    contributes ``log |Q_i| - log |P_i|`` (``form="sum"``, the paper's) or ``log |Q_i|`` (``form="out"``),
    with Q_i the cross-trajectory candidates (P_i is a subset of Q_i): the result depends on the batch's
    and the bank's metadata only (trajectory, label, window, valid slots), not on any embedding or
    temperature. Returns a :class:`TermOut` averaged like :func:`physics_loss` (0 and ``n_used = 0``
    when no anchor has a positive, as the loss is then)."""
    rel = rel or build_relations(traj, label, window, bank, binary=binary, anchors=anchors)
    has_pos = rel.pos_phys.any(dim=1) & rel.phys_anchor                    # (M,) anchors the term uses
    n_used = int(has_pos.sum())
    n_skipped = int(rel.phys_anchor.sum()) - n_used
    if n_used == 0:
        return TermOut(torch.zeros(()), 0, n_skipped)
    n_q = (rel.cross[has_pos] | rel.pos_phys[has_pos]).sum(1).double()   # (U,) |Q_i|
    n_p = rel.pos_phys[has_pos].sum(1).double()                          # (U,) |P_i|
    if form == "sum":
        per = torch.log(n_q) - torch.log(n_p)
    elif form == "out":
        per = torch.log(n_q)
    else:
        raise ValueError(f"unknown InfoNCE form {form!r} (expected 'sum' or 'out')")
    return TermOut(per.mean().float(), n_used, n_skipped)


def variance_loss(x: torch.Tensor, gamma: float = 1.0, eps: float = 1e-4) -> torch.Tensor:
    """VICReg variance hinge: mean_j relu(gamma - sqrt(Var(x_:,j) + eps)); ``x`` (M, D), unbiased Var.

    Where it applies is ``train.var_on``. Measured on the `cpu` PHARL run (full frames, seed 0): on the
    pre-normalisation projections ``p`` the hinge is 0.74 in epoch 0, 0.15 in epoch 1 and 0.0002-0.004
    from epoch 2 on (``p`` grows its norm and the term switches off), while on ``sqrt(D) z`` of the same
    trained encoder it is 0.30 (per-dimension std of z 0.064 against 0.088 for an isotropic embedding),
    i.e. it would still act. Chosen by the lever study (person crops, seed 0, selection world
    ``figures/03_lever_study.csv``): with the hinge on ``sqrt(D) z`` (``var_on="z"``, the default) PHARL's
    Spearman rho was 0.152 [0.042, 0.253] and the classes ordered, against -0.059 [-0.178, 0.056] with it
    on ``p``; its last-epoch value was 0.064 instead of 0.001.
    """
    if x.shape[0] < 2:
        return x.sum() * 0.0
    std = torch.sqrt(x.var(dim=0) + eps)                                   # (D,)
    return torch.relu(gamma - std).mean()


def lambda_phys_at(step: int, steps_per_epoch: int, lambda_phys: float, warmup_epochs: int) -> float:
    """Warm-up of the physics weight: linear from 0 to ``lambda_phys`` over ``warmup_epochs`` epochs (per step)."""
    if warmup_epochs <= 0:
        return float(lambda_phys)
    frac = step / float(max(1, warmup_epochs * steps_per_epoch))
    return float(lambda_phys) * min(1.0, frac)


def pharl_objective(z: torch.Tensor, p: torch.Tensor, traj, label, window, bank: Candidates | None, *,
                    tau: float, tau_p: float, mask: bool, physics: bool, binary: bool, var: bool,
                    lambda_phys: float, lambda_var: float, form: str = "sum", var_on: str = "p",
                    phys_form: str | None = None, times: torch.Tensor | None = None, dt_pos: float = 0.0,
                    phys_anchors: str = "contact"):
    """Eq. (3): L = L_motion + lambda_phys L_physics + lambda_var L_var.

    ``z`` (M, D) normalised, ``p`` (M, D) pre-normalisation projections. L_var is the VICReg variance
    hinge on ``p`` (``var_on="p"``, default) or on ``sqrt(D) * z`` (``var_on="z"``: on the sphere the
    per-dimension std of an isotropic embedding is ~1/sqrt(D), so the rescaled hinge is ~0 there and
    grows with collapse, and it cannot be satisfied by inflating the norm of ``p``). ``form`` is the
    InfoNCE form of both terms, ``phys_form`` (if given) that of L_physics alone; ``times`` / ``dt_pos``
    limit the trajectory positives in time and ``phys_anchors`` says which anchors L_physics takes
    (:func:`build_relations`). Returns
    ``(total, terms, stats)``: ``terms`` maps "motion"/"physics"/"var" to scalar tensors (zeros for
    disabled terms); ``stats`` counts used/skipped anchors per term.
    """
    rel = build_relations(traj, label, window, bank, binary=binary, times=times, dt_pos=dt_pos, anchors=phys_anchors)
    sim = similarity(z, bank)                                              # (M, N)
    mot = motion_loss(z, traj, label, window, bank, tau=tau, mask=mask, form=form, rel=rel, sim=sim)
    zero = z.sum() * 0.0
    phy = physics_loss(z, traj, label, window, bank, tau_p=tau_p, binary=binary, form=phys_form or form,
                       rel=rel, sim=sim) if physics else TermOut(zero, 0, 0)
    if not var:
        l_var = zero
    elif var_on == "p":
        l_var = variance_loss(p)                                           # pre-normalisation projections
    elif var_on == "z":
        l_var = variance_loss(z * z.shape[1] ** 0.5)                       # unit sphere, rescaled: gamma ~ 1/sqrt(D)
    else:
        raise ValueError(f"var_on must be 'p' or 'z', got {var_on!r}")
    total = mot.loss + lambda_phys * phy.loss + lambda_var * l_var
    terms = {"motion": mot.loss, "physics": phy.loss, "var": l_var}
    stats = {"used_motion": mot.n_used, "skipped_motion": mot.n_skipped,
             "used_physics": phy.n_used, "skipped_physics": phy.n_skipped}
    return total, terms, stats
