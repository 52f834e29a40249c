"""Retargeting estimated 3D joints (docs/design.md §6) onto the de Leva humanoid (paper §3.4; docs/physics.md §3).

1. :func:`estimate_body` - stature = the median, over limb and trunk bones, of observed bone length / the
   model's bone length per metre of stature (a motion made by the model itself gives its stature back
   exactly), under the de Leva male or female proportions, whichever makes the bones agree best.
2. :func:`humanoid_for` - ``humanoid.build_humanoid`` at that stature and a fixed default mass (72.5 kg:
   body mass cannot be recovered from video; impulses scale with it, docs/physics.md §1b).
3. :func:`fit_joints` - damped-least-squares IK on the 17 site Jacobians (``mj_jacSite``), frame by frame,
   warm-started from the previous frame, Levenberg-Marquardt step control, hinge angles clamped to their
   ranges; joint weights = confidence (missing joints weigh 0; frames with fewer than 6 joints hold the
   previous pose and are reported).
4. Floor alignment - the ``floor_percentile``-th lowest per-frame foot-sole height is moved to z = 0.

:func:`retarget` runs all four and returns a :class:`RetargetResult` with ``qpos`` (T, nq) and the per-joint
fit error (T, 17) in metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco

from . import humanoid as H

DEFAULT_MASS = 72.5
REF_STATURE = 1.75
# bones used for the stature estimate (neck/head definitions differ between estimators)
_STATURE_BONES = (("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"),
                  ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"),
                  ("r_elbow", "r_wrist"), ("pelvis", "spine"), ("spine", "thorax"), ("l_hip", "r_hip"),
                  ("l_shoulder", "r_shoulder"))
_JI = {n: i for i, n in enumerate(H.H36M_JOINTS)}
_REF_CACHE: dict = {}


def site_ids(model) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in H.H36M_JOINTS])
    if (ids < 0).any():
        raise ValueError("model lacks the Human3.6M sites (build it with humanoid.build_humanoid)")
    return ids


def _ref_bone_ratios(sex: str = "male") -> np.ndarray:
    """Model bone lengths per metre of stature, in :data:`_STATURE_BONES` order (cached)."""
    if sex not in _REF_CACHE:
        spec = H.build_humanoid(REF_STATURE, DEFAULT_MASS, sex)
        m = H.load_model(H.compose_model_xml(spec))
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        p = d.site_xpos[site_ids(m)]
        _REF_CACHE[sex] = np.array([np.linalg.norm(p[_JI[a]] - p[_JI[b]]) for a, b in _STATURE_BONES]) / REF_STATURE
    return _REF_CACHE[sex]


def estimate_stature(joints, sex: str = "male", lo: float = 1.0, hi: float = 2.3) -> float:
    """Stature (m) under ``sex`` proportions from the median bone lengths of (T, 17, 3) H36M joints, clipped
    to [lo, hi]."""
    est = _stature_estimates(joints, sex)
    if len(est) == 0:
        raise ValueError("no finite bone to estimate stature from")
    return float(np.clip(np.median(est), lo, hi))


def _stature_estimates(joints, sex: str) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    est = []
    for (a, b), r in zip(_STATURE_BONES, _ref_bone_ratios(sex)):
        L = np.linalg.norm(j[:, _JI[a]] - j[:, _JI[b]], axis=-1)
        L = L[np.isfinite(L)]
        if len(L):
            est.append(np.median(L) / r)
    return np.array(est)


def estimate_body(joints, lo: float = 1.0, hi: float = 2.3) -> tuple[float, str]:
    """(stature, sex): the de Leva proportions (male or female) under which the per-bone stature estimates
    agree best (smallest relative median absolute deviation), and the stature under them."""
    best = None
    for sex in ("male", "female"):
        est = _stature_estimates(joints, sex)
        if len(est) == 0:
            raise ValueError("no finite bone to estimate stature from")
        med = float(np.median(est))
        spread = float(np.median(np.abs(est - med)) / med)
        if best is None or spread < best[0] - 1e-9:
            best = (spread, float(np.clip(med, lo, hi)), sex)
    return best[1], best[2]


def humanoid_for(stature: float, mass: float | None = None, sex: str = "male") -> H.HumanoidSpec:
    return H.build_humanoid(float(stature), float(DEFAULT_MASS if mass is None else mass), sex)


# ----------------------------------------------------------------------------------------------------------
# IK
# ----------------------------------------------------------------------------------------------------------
class IKSolver:
    """Damped-least-squares IK of the 17 H36M sites of one compiled humanoid model."""

    def __init__(self, model, lam: float = 1e-3, tol: float = 0.002, min_joints: int = 6):
        self.m = model
        self.d = mujoco.MjData(model)
        self.sid = site_ids(model)
        self.lam = lam
        self.tol = tol
        self.min_joints = min_joints
        self.jac = np.zeros((3 * len(self.sid), model.nv))
        hinge = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self.h_adr = model.jnt_qposadr[hinge]
        self.h_lo = model.jnt_range[hinge, 0].copy()
        self.h_hi = model.jnt_range[hinge, 1].copy()
        self._eye = np.eye(model.nv)
        # for solve's loop, made once: per-site (3, nv) views of the Jacobian with plain-int site ids, and
        # the hinges' qpos addresses as a slice when they are contiguous (they are in build_humanoid's models)
        self._jac_rows = [(self.jac[3 * k:3 * k + 3], int(s)) for k, s in enumerate(self.sid)]
        contiguous = len(self.h_adr) and np.array_equal(self.h_adr, np.arange(self.h_adr[0], self.h_adr[0] + len(self.h_adr)))
        self._h_idx = slice(int(self.h_adr[0]), int(self.h_adr[0]) + len(self.h_adr)) if contiguous else self.h_adr

    def sites(self, qpos) -> np.ndarray:
        self.d.qpos[:] = qpos
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.sid].copy()

    def initial_guess(self, target: np.ndarray, w: np.ndarray) -> np.ndarray:
        """qpos0 hinges, root at the pelvis target, root orientation from the hips and the trunk."""
        q = self.m.qpos0.copy()
        ok = w > 0
        if ok[_JI["pelvis"]]:
            q[:3] = target[_JI["pelvis"]]
        elif ok.any():
            q[:3] = np.nanmean(target[ok], axis=0)
        if ok[_JI["l_hip"]] and ok[_JI["r_hip"]] and ok[_JI["thorax"]] and ok[_JI["pelvis"]]:
            y = target[_JI["l_hip"]] - target[_JI["r_hip"]]
            z = target[_JI["thorax"]] - target[_JI["pelvis"]]
            if np.linalg.norm(y) > 1e-6 and np.linalg.norm(z) > 1e-6:
                y /= np.linalg.norm(y)
                z = z - (z @ y) * y
                z /= max(np.linalg.norm(z), 1e-9)
                x = np.cross(y, z)
                R = np.stack([x, y, z], axis=1)
                quat = np.zeros(4)
                mujoco.mju_mat2Quat(quat, R.ravel())
                q[3:7] = quat
        return q

    def solve_global(self, target: np.ndarray, weights: np.ndarray, iters: int = 60, restarts: int = 8,
                     seed: int = 0, accept: float = 0.01) -> np.ndarray:
        """Fit a frame without a warm start: the geometric initial guess, then (while the worst joint is off by
        more than ``accept`` m) restarts from hinge angles drawn within half their ranges; best kept."""
        from ..seeding import rng as make_rng

        w = np.clip(weights, 0, None)
        guess = self.initial_guess(target, w)
        best = self.solve(target, w, guess, iters)
        best_err = self._max_err(best, target, w)
        g = make_rng(seed, "ik-restart")
        for _ in range(restarts):
            if best_err < accept:
                break
            q0 = guess.copy()
            q0[self.h_adr] = g.uniform(0.5 * self.h_lo, 0.5 * self.h_hi)
            q = self.solve(target, w, q0, iters)
            err = self._max_err(q, target, w)
            if err < best_err:
                best, best_err = q, err
        return best

    def _max_err(self, q, target, w) -> float:
        ok = (w > 0) & np.isfinite(target).all(-1)
        return float(np.linalg.norm(self.sites(q)[ok] - target[ok], axis=-1).max()) if ok.any() else 0.0

    def _cost(self, pos, target, w):
        e = (target - pos) * w[:, None]
        return float((e * e).sum()), e

    def solve(self, target: np.ndarray, weights: np.ndarray, q0: np.ndarray, iters: int = 20) -> np.ndarray:
        """Fit one frame: returns qpos. ``target`` (17, 3) with NaN allowed where ``weights`` is 0.

        Levenberg-Marquardt on the weighted site errors. The loop does the plain algorithm's arithmetic in the
        same order, without its redundant work (bit-identical; ``tests/test_retarget.py`` compares it with the
        plain loop): ``data`` already holds the kinematics of the current pose when an iteration starts (the
        initial pose or the step just accepted), the damping matrix ``I + diag(A)`` is built once per
        iteration, and the linear solve and the clamp call numpy's own (g)ufuncs without their Python wrappers.
        """
        m, d = self.m, self.d
        w = np.sqrt(np.clip(weights, 0, None))
        tgt = np.where(np.isfinite(target), target, 0.0)
        q = q0.copy()
        lam = self.lam
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        cost, e = self._cost(d.site_xpos[self.sid], tgt, w)
        stop = self.tol ** 2 * np.max(w) ** 2
        jac = self.jac
        w3, wcol = np.repeat(w, 3)[:, None], w[:, None]
        sid, h_idx, h_lo, h_hi, eye = self.sid, self._h_idx, self.h_lo, self.h_hi, self._eye
        diag = slice(None, None, m.nv + 1)
        jac_site, kinematics, integrate = mujoco.mj_jacSite, mujoco.mj_kinematics, mujoco.mj_integratePos
        for _ in range(iters):
            if (e * e).sum(1).max() < stop:
                break
            mujoco.mj_comPos(m, d)                       # d holds the kinematics of q
            for rows, s in self._jac_rows:
                jac_site(m, d, rows, None, s)
            Jw = jac * w3
            A = Jw.T @ Jw
            g = Jw.T @ e.ravel()
            damp = eye.copy()                            # = eye + np.diag(np.diag(A))
            damp.flat[diag] += A.diagonal()
            while True:
                dq = _solve(A + lam * damp, g)
                qn = q.copy()
                integrate(m, qn, dq, 1.0)
                qn[h_idx] = _clip(qn[h_idx], h_lo, h_hi)
                d.qpos[:] = qn
                kinematics(m, d)
                en = (tgt - d.site_xpos[sid]) * wcol      # = self._cost
                cn = float((en * en).sum())
                if cn < cost:
                    q, cost, e = qn, cn, en
                    lam = max(lam * 0.3, 1e-6)
                    break
                lam *= 10.0
                if lam > 1e4:
                    break
            if lam > 1e4:
                break
        return q


_clip = getattr(np, "_core", np).umath.clip        # the ufunc np.clip(a, lo, hi) calls


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for float64 ``a`` (n, n) and ``b`` (n,): the same LAPACK gufunc, called without
    the wrapper's checks; a non-finite result (a singular ``a``) goes through ``np.linalg.solve``, which raises."""
    x = _umath_solve1(a, b)                     # float64 in: the gufunc's "dd->d" loop
    if not np.isfinite(x).all():
        return np.linalg.solve(a, b)
    return x


try:
    from numpy.linalg import _umath_linalg as _UL
    _umath_solve1 = _UL.solve1
except (ImportError, AttributeError):            # pragma: no cover - another numpy layout
    def _umath_solve1(a, b):
        return np.linalg.solve(a, b)


def fit_joints(model, joints, conf=None, iters_first: int = 60, iters: int = 12, tol: float = 0.002,
               name: str = "motion") -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Frame-by-frame IK. Returns ``qpos`` (T, nq), per-joint fit error (T, 17) in m (NaN where the joint
    is missing), and a report of held frames."""
    j = np.asarray(joints, dtype=np.float64)
    T = j.shape[0]
    c = np.ones(j.shape[:2]) if conf is None else np.asarray(conf, dtype=np.float64)
    valid = np.isfinite(j).all(-1) & (c > 0)
    wts = np.where(valid, np.clip(c, 0.05, 1.0), 0.0)
    ik = IKSolver(model, tol=tol)
    qpos = np.zeros((T, model.nq))
    err = np.full((T, 17), np.nan)
    report = []
    q = None
    held = []
    for t in range(T):
        if valid[t].sum() < ik.min_joints:
            held.append(t)
            if q is not None:
                qpos[t] = q
            continue
        if q is None:
            q = ik.solve_global(j[t], wts[t], iters_first)
            # frames held before the first fitted one take its pose
            qpos[:t] = q
        else:
            q = ik.solve(j[t], wts[t], q, iters)
        qpos[t] = q
        p = ik.sites(q)
        err[t, valid[t]] = np.linalg.norm(p[valid[t]] - j[t, valid[t]], axis=-1)
    if q is None:
        raise ValueError(f"{name}: no frame with at least {ik.min_joints} observed joints")
    if held:
        report.append({"traj": name, "kind": "ik_held", "frames": len(held),
                       "reason": f"{len(held)} frames with < {ik.min_joints} joints held at the previous pose"})
    return qpos, err, report


# ----------------------------------------------------------------------------------------------------------
# floor
# ----------------------------------------------------------------------------------------------------------
def _bottoms(z: np.ndarray, R: np.ndarray, size: np.ndarray, typ: np.ndarray) -> np.ndarray:
    """Lowest world z of geoms from their centre heights ``z`` (..., G), flat orientations ``R`` (..., G, 9),
    sizes (G, 3) and types (G,): spheres, capsules and boxes; inf for any other type."""
    out = np.full(z.shape, np.inf)
    sph = typ == mujoco.mjtGeom.mjGEOM_SPHERE
    cap = typ == mujoco.mjtGeom.mjGEOM_CAPSULE
    box = typ == mujoco.mjtGeom.mjGEOM_BOX
    out[..., sph] = z[..., sph] - size[sph, 0]
    out[..., cap] = z[..., cap] - np.abs(R[..., cap, 8]) * size[cap, 1] - size[cap, 0]
    out[..., box] = z[..., box] - (np.abs(R[..., box, 6:9]) * size[box]).sum(-1)
    return out


def geom_bottoms(model, data, geom_ids=None) -> np.ndarray:
    """Lowest world z of each geom (spheres, capsules, boxes) after kinematics."""
    g = np.arange(model.ngeom) if geom_ids is None else np.asarray(geom_ids)
    return _bottoms(data.geom_xpos[g, 2], data.geom_xmat[g], model.geom_size[g], model.geom_type[g])


def body_geoms(model, bodies=None) -> np.ndarray:
    """Geom ids belonging to the named humanoid bodies (all humanoid bodies by default)."""
    names = H.BODIES if bodies is None else bodies
    bids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in names}
    return np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in bids], dtype=np.int64)


def lowest_points(model, qpos, bodies=None) -> np.ndarray:
    """(T,) lowest point of the named bodies' geoms per frame of ``qpos`` (T, nq).

    The frames' geom heights and orientations are gathered first and :func:`geom_bottoms`' arithmetic then
    runs once over all frames (bit-identical; ``tests/test_retarget.py`` compares it with the per-frame loop)."""
    d = mujoco.MjData(model)
    g = body_geoms(model, bodies)
    T = len(qpos)
    z = np.empty((T, len(g)))
    R = np.empty((T, len(g), 9))
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        z[t] = d.geom_xpos[g, 2]
        R[t] = d.geom_xmat[g]
    bottoms = _bottoms(z, R, model.geom_size[g], model.geom_type[g])     # (T, G)
    return bottoms.min(axis=1) if len(g) else np.full(T, np.inf)


def align_floor(model, qpos, percentile: float = 5.0, bodies=("l_foot", "r_foot")) -> tuple[np.ndarray, float]:
    """Shift the root height so the ``percentile``-th lowest foot-sole height is z = 0."""
    low = lowest_points(model, qpos, bodies)
    shift = float(np.percentile(low, percentile))
    q = qpos.copy()
    q[:, 2] -= shift
    return q, shift


# ----------------------------------------------------------------------------------------------------------
# front door
# ----------------------------------------------------------------------------------------------------------
@dataclass
class RetargetResult:
    qpos: np.ndarray          # (T, nq)
    fit_error: np.ndarray     # (T, 17) m, NaN where the joint was missing
    stature: float
    mass: float
    sex: str
    spec: H.HumanoidSpec
    fps: float
    floor_shift: float        # m subtracted from the root height
    report: list = field(default_factory=list)

    @property
    def mean_error(self) -> float:
        return float(np.nanmean(self.fit_error))


def retarget(joints, conf=None, fps: float = 30.0, stature: float | None = None, mass: float | None = None,
             sex: str | None = None, floor_percentile: float = 5.0, name: str = "motion", **ik_kw) -> RetargetResult:
    """H36M-17 joints (T, 17, 3; NaN allowed) -> humanoid qpos (T, nq) + per-joint fit error (T, 17).

    ``stature`` / ``sex`` default to :func:`estimate_body` (the sex only selects de Leva proportions);
    ``mass`` to :data:`DEFAULT_MASS`."""
    if sex is None:
        H_est, sex = estimate_body(joints)
        if stature is not None:
            H_est = float(stature)
    else:
        H_est = estimate_stature(joints, sex) if stature is None else float(stature)
    spec = humanoid_for(H_est, mass, sex)
    model = H.load_model(H.compose_model_xml(spec))
    qpos, err, rep = fit_joints(model, joints, conf, name=name, **ik_kw)
    shift = 0.0
    if floor_percentile is not None:
        qpos, shift = align_floor(model, qpos, floor_percentile)
    return RetargetResult(qpos, err, H_est, spec.mass, sex, spec, float(fps), shift, rep)
