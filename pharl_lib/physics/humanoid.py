"""Procedural de Leva humanoid for MuJoCo (paper §3.4; facts in docs/physics.md §1, §2, §6).

A 16-body capsule model scaled by stature with segment masses = de Leva (1996) fractions x body mass:
pelvis (free joint), abdomen, thorax, head, and left/right upper arm, forearm, hand, thigh, shank, foot.
Every non-root joint is a hinge (triplets at trunk, neck, shoulders and hips; one hinge at elbows and
knees; two at wrists and ankles) driven by a PD ``position`` actuator, so the same model serves
scripted control and limp simulation (gains set to zero). At ``qpos0`` the body stands upright on
the floor facing +x (left = +y); hinge angles are zero in that pose and positive angles mean flexion
(hips, shoulders, trunk forward, elbows, knees, ankle dorsiflexion) and abduction.

Body geoms collide with the environment (every geom of ``<worldbody>``) but not with each other
(``contype=2, conaffinity=1``), which keeps the model cheap and stable. Per body, native contact
sensors against ``world`` give the net contact force (world frame) and up to four per-contact normal
forces; a ``framelinvel`` sensor gives the body's CoM velocity. Sites mark the 17 Human3.6M joints.
"""
from __future__ import annotations

import re

from dataclasses import dataclass, field

import numpy as np

from ..outcomes import group_of

BODIES = ("pelvis", "abdomen", "thorax", "head",
          "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm", "r_forearm", "r_hand",
          "l_thigh", "l_shank", "l_foot", "r_thigh", "r_shank", "r_foot")

BODY_GROUP = {b: group_of(b) for b in BODIES}   # body -> "head" / "trunk" / "arm" / "leg" (outcomes.py)

H36M_JOINTS = ("pelvis", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "spine", "thorax",
               "neck", "head", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")

# de Leva (1996) mass fractions (docs/physics.md §1a); trunk split upper/middle/lower = thorax/abdomen/pelvis.
MASS_FRACTIONS = {
    "male": {"head": 0.0694, "thorax": 0.1596, "abdomen": 0.1633, "pelvis": 0.1117, "upper_arm": 0.0271,
             "forearm": 0.0162, "hand": 0.0061, "thigh": 0.1416, "shank": 0.0433, "foot": 0.0137},
    "female": {"head": 0.0668, "thorax": 0.1545, "abdomen": 0.1465, "pelvis": 0.1247, "upper_arm": 0.0255,
               "forearm": 0.0138, "hand": 0.0056, "thigh": 0.1478, "shank": 0.0481, "foot": 0.0129},
}
# de Leva (1996) segment lengths / stature (docs/physics.md §1b; female limbs from the 1735 mm reference).
LENGTH_FRACTIONS = {
    "male": {"head": 0.1395, "thorax": 170.7 / 1741, "abdomen": 215.5 / 1741, "pelvis": 145.7 / 1741,
             "upper_arm": 0.1618, "forearm": 0.1545, "hand": 0.0495, "thigh": 0.2425, "shank": 0.2493,
             "foot": 0.1482},
    "female": {"head": 0.1395, "thorax": 170.7 / 1741, "abdomen": 215.5 / 1741, "pelvis": 145.7 / 1741,
               "upper_arm": 275.1 / 1735, "forearm": 264.3 / 1735, "hand": 78.0 / 1735, "thigh": 368.5 / 1735,
               "shank": 432.3 / 1735, "foot": 228.3 / 1735},
}
ANKLE_HEIGHT = 0.039   # Drillis & Contini, fraction of stature
NECK_GAP = 1.0 - ANKLE_HEIGHT - sum(LENGTH_FRACTIONS["male"][k] for k in
                                    ("thigh", "shank", "pelvis", "abdomen", "thorax", "head"))

# Hinges: (name, body, axis, range in degrees, gain class). Positive = flexion / abduction.
_JOINTS = [
    ("abdomen_x", "abdomen", (1, 0, 0), (-35, 35), "trunk"),
    ("abdomen_y", "abdomen", (0, 1, 0), (-30, 70), "trunk"),
    ("abdomen_z", "abdomen", (0, 0, 1), (-35, 35), "trunk"),
    ("thorax_x", "thorax", (1, 0, 0), (-25, 25), "trunk"),
    ("thorax_y", "thorax", (0, 1, 0), (-20, 40), "trunk"),
    ("thorax_z", "thorax", (0, 0, 1), (-30, 30), "trunk"),
    ("neck_x", "head", (1, 0, 0), (-40, 40), "neck"),
    ("neck_y", "head", (0, 1, 0), (-50, 60), "neck"),
    ("neck_z", "head", (0, 0, 1), (-70, 70), "neck"),
]
for _s, _sg in (("l", 1), ("r", -1)):
    _JOINTS += [
        (f"{_s}_shoulder_x", f"{_s}_upper_arm", (_sg, 0, 0), (-30, 160), "shoulder"),
        (f"{_s}_shoulder_y", f"{_s}_upper_arm", (0, -1, 0), (-60, 170), "shoulder"),
        (f"{_s}_shoulder_z", f"{_s}_upper_arm", (0, 0, _sg), (-80, 80), "shoulder"),
        (f"{_s}_elbow", f"{_s}_forearm", (0, -1, 0), (0, 150), "elbow"),
        (f"{_s}_wrist_y", f"{_s}_hand", (0, -1, 0), (-70, 70), "wrist"),
        (f"{_s}_wrist_x", f"{_s}_hand", (_sg, 0, 0), (-30, 30), "wrist"),
    ]
for _s, _sg in (("l", 1), ("r", -1)):
    _JOINTS += [
        (f"{_s}_hip_x", f"{_s}_thigh", (_sg, 0, 0), (-30, 50), "hip"),
        (f"{_s}_hip_y", f"{_s}_thigh", (0, -1, 0), (-30, 125), "hip"),
        (f"{_s}_hip_z", f"{_s}_thigh", (0, 0, _sg), (-45, 45), "hip"),
        (f"{_s}_knee", f"{_s}_shank", (0, 1, 0), (0, 150), "knee"),
        (f"{_s}_ankle_y", f"{_s}_foot", (0, -1, 0), (-45, 30), "ankle"),
        (f"{_s}_ankle_x", f"{_s}_foot", (_sg, 0, 0), (-25, 25), "ankle"),
    ]
JOINT_NAMES = tuple(j[0] for j in _JOINTS)   # = kinematic-tree order (qpos[7:], actuators)
JOINT_CLASS = {j[0]: j[4] for j in _JOINTS}
# Position-actuator stiffness per (kg x m) of the body, and forcerange per (kg x m).
KP_PER_KGM = {"trunk": 9.0, "neck": 2.0, "shoulder": 2.0, "elbow": 1.2, "wrist": 0.4, "hip": 9.0,
              "knee": 8.0, "ankle": 5.0}
KV_RATIO = 0.08          # kv = KV_RATIO * kp (s)
FORCE_PER_KGM = {"trunk": 12.0, "neck": 2.5, "shoulder": 4.0, "elbow": 2.5, "wrist": 0.8, "hip": 14.0,
                 "knee": 12.0, "ankle": 8.0}

DEFAULT_RGBA = {"shirt": (0.2, 0.35, 0.7, 1.0), "pants": (0.25, 0.25, 0.3, 1.0),
                "skin": (0.85, 0.68, 0.55, 1.0), "shoes": (0.1, 0.1, 0.1, 1.0)}
_PART_OF = {"pelvis": "pants", "abdomen": "shirt", "thorax": "shirt", "head": "skin", "upper_arm": "shirt",
            "forearm": "shirt", "hand": "skin", "thigh": "pants", "shank": "pants", "foot": "shoes"}

DEFAULT_FLOOR = ('<light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>\n'
                 '<geom name="floor" type="plane" size="20 20 0.1" rgba="0.6 0.6 0.6 1"/>')


@dataclass
class HumanoidSpec:
    """A built humanoid: anthropometry plus the MJCF fragments that :func:`compose_model_xml` joins."""

    stature: float
    mass: float
    sex: str
    segment_lengths: dict
    segment_masses: dict
    body_xml: str          # the <body> tree for <worldbody>
    actuator_xml: str      # one PD position actuator per hinge
    sensor_xml: str        # per body: contact (net + normals) against world, CoM velocity
    contact_xml: str       # <contact> excludes (none needed: body geoms never collide with each other)
    default_xml: str
    hip_height: float
    kp: dict = field(default_factory=dict)       # joint -> nominal kp (N·m/rad)

    def total_mass(self) -> float:
        """Sum of the 16 body masses (kg)."""
        return float(sum(self.segment_masses[b] for b in BODIES))


def _f(*v) -> str:
    return " ".join(f"{x:.5g}" for x in v)


def _seg(body: str) -> str:
    return body[2:] if body[:2] in ("l_", "r_") else body


def _joint_xml(b: str) -> str:
    out = []
    for name, body, axis, (lo, hi), _ in _JOINTS:
        if body == b:
            out.append(f'<joint name="{name}" axis="{_f(*axis)}" range="{np.radians(lo):.4f} {np.radians(hi):.4f}"/>')
    return "".join(out)


# The parts of the MJCF that do not depend on stature, mass, sex or colours, written once.
_JOINT_XML = {b: _joint_xml(b) for b in BODIES}                      # body -> its <joint> elements
_CTRLRANGE = {j: f"{np.radians(lo):.4f} {np.radians(hi):.4f}" for j, _, _, (lo, hi), _ in _JOINTS}
_SENSOR_XML = "\n".join(
    [x for b in BODIES for x in (
        f'<contact name="cf_{b}" body1="{b}" body2="world" data="force" reduce="netforce"/>',
        f'<contact name="cn_{b}" body1="{b}" body2="world" data="force" reduce="maxforce" num="4"/>')]
    + [f'<framelinvel name="v_{b}" objtype="body" objname="{b}"/>' for b in BODIES])
_DEFAULT_XML = ('<default class="pharl_body">'
                '<joint type="hinge" armature="0.02" damping="1.0" limited="true"/>'
                '<geom contype="2" conaffinity="1" condim="3"/>'
                '<site group="4" rgba="1 0 0 1"/></default>')


def build_humanoid(stature: float, mass: float, sex: str = "male", rgba: dict | None = None,
                   girth: float = 1.0) -> HumanoidSpec:
    """Build the de Leva humanoid for ``stature`` (m, 1.0-2.3) and ``mass`` (kg, 30-200).

    ``rgba`` optionally maps "shirt" / "pants" / "skin" / "shoes" to RGBA tuples (clothing colours).
    ``girth`` > 1 wraps every capsule and sphere in a render-only shell that much wider (massless, never
    colliding: ``contype`` / ``conaffinity`` 0, ``group`` 1), so the body looks fuller and moves the same.
    """
    if not (isinstance(stature, (int, float)) and np.isfinite(stature) and 1.0 <= stature <= 2.3):
        raise ValueError(f"stature must be in [1.0, 2.3] m, got {stature!r}")
    if not (isinstance(mass, (int, float)) and np.isfinite(mass) and 30.0 <= mass <= 200.0):
        raise ValueError(f"mass must be in [30, 200] kg, got {mass!r}")
    if sex not in MASS_FRACTIONS:
        raise ValueError(f"sex must be 'male' or 'female', got {sex!r}")
    H, M = float(stature), float(mass)
    colours = dict(DEFAULT_RGBA)
    colours.update(rgba or {})
    mf, lf = MASS_FRACTIONS[sex], dict(LENGTH_FRACTIONS[sex])
    # Trunk fills what the legs, head and neck leave, in de Leva proportions (exactly de Leva for males).
    trunk = 1.0 - ANKLE_HEIGHT - lf["thigh"] - lf["shank"] - lf["head"] - NECK_GAP
    t_ref = sum(LENGTH_FRACTIONS["male"][k] for k in ("pelvis", "abdomen", "thorax"))
    for k in ("pelvis", "abdomen", "thorax"):
        lf[k] = LENGTH_FRACTIONS["male"][k] * trunk / t_ref
    L = {k: v * H for k, v in lf.items()}
    total = sum(mf[_seg(b)] for b in BODIES)          # 1.0 (female table rounds to 0.9999)
    seg_mass = {b: mf[_seg(b)] / total * M for b in BODIES}
    hip_h = (ANKLE_HEIGHT * H) + L["thigh"] + L["shank"]
    kgm = M * H
    kp = {j: KP_PER_KGM[JOINT_CLASS[j]] * kgm for j in JOINT_NAMES}

    part_rgba = {}

    def rgba_of(b):
        part = _PART_OF[_seg(b)]
        if part not in part_rgba:
            part_rgba[part] = _f(*colours[part])
        return part_rgba[part]

    joints_of = _JOINT_XML.__getitem__

    def geom(b, extra, share=1.0, name=None):
        nm = name or b
        out = f'<geom name="{nm}" {extra} mass="{seg_mass[b] * share:.5g}" rgba="{rgba_of(b)}"/>'
        if girth != 1.0 and ('type="capsule"' in extra or 'type="sphere"' in extra):
            size = re.search(r'size="([^"]+)"', extra)
            wide = re.sub(r'size="[^"]+"', f'size="{float(size.group(1)) * girth:.4g}"', extra)
            out += (f'<geom name="{nm}_shell" {wide} mass="0" contype="0" conaffinity="0" group="1" '
                    f'rgba="{rgba_of(b)}"/>')
        return out

    r = {"pelvis": 0.06 * H, "abdomen": 0.055 * H, "thorax": 0.06 * H, "head": 0.045 * H,
         "upper_arm": 0.022 * H, "forearm": 0.019 * H, "hand": 0.016 * H, "thigh": 0.036 * H,
         "shank": 0.028 * H}
    hw = {"pelvis": 0.04 * H, "abdomen": 0.03 * H, "thorax": 0.04 * H}
    sh_y, hip_y = 0.105 * H, 0.05 * H
    sh_z = 0.818 * H - (hip_h + L["pelvis"] + L["abdomen"])   # shoulder height in the thorax frame

    def arm(s, sg):
        return (f'<body name="{s}_upper_arm" pos="{_f(0, sg * sh_y, sh_z)}">{joints_of(f"{s}_upper_arm")}'
                f'<site name="{s}_shoulder" size="0.01"/>'
                + geom(f"{s}_upper_arm", f'type="capsule" fromto="{_f(0, 0, 0, 0, 0, -L["upper_arm"])}" size="{r["upper_arm"]:.4g}"')
                + f'<body name="{s}_forearm" pos="{_f(0, 0, -L["upper_arm"])}">{joints_of(f"{s}_forearm")}'
                f'<site name="{s}_elbow" size="0.01"/>'
                + geom(f"{s}_forearm", f'type="capsule" fromto="{_f(0, 0, 0, 0, 0, -L["forearm"])}" size="{r["forearm"]:.4g}"')
                + f'<body name="{s}_hand" pos="{_f(0, 0, -L["forearm"])}">{joints_of(f"{s}_hand")}'
                f'<site name="{s}_wrist" size="0.01"/>'
                + geom(f"{s}_hand", f'type="capsule" fromto="{_f(0, 0, -0.01 * H, 0, 0, -0.08 * H)}" size="{r["hand"]:.4g}"')
                + "</body></body></body>")

    def leg(s, sg):
        fl = L["foot"]
        ah = ANKLE_HEIGHT * H
        return (f'<body name="{s}_thigh" pos="{_f(0, sg * hip_y, 0)}">{joints_of(f"{s}_thigh")}'
                f'<site name="{s}_hip" size="0.01"/>'
                + geom(f"{s}_thigh", f'type="capsule" fromto="{_f(0, 0, 0, 0, 0, -L["thigh"])}" size="{r["thigh"]:.4g}"')
                + f'<body name="{s}_shank" pos="{_f(0, 0, -L["thigh"])}">{joints_of(f"{s}_shank")}'
                f'<site name="{s}_knee" size="0.01"/>'
                + geom(f"{s}_shank", f'type="capsule" fromto="{_f(0, 0, 0, 0, 0, -L["shank"])}" size="{r["shank"]:.4g}"')
                + f'<body name="{s}_foot" pos="{_f(0, 0, -L["shank"])}">{joints_of(f"{s}_foot")}'
                f'<site name="{s}_ankle" size="0.01"/>'
                + geom(f"{s}_foot", f'type="box" pos="{_f(0.25 * fl, 0, -ah / 2)}" size="{_f(fl / 2, 0.0275 * H, ah / 2)}"')
                + "</body></body></body>")

    head_c = L["head"] - r["head"]
    body_xml = (
        f'<body name="pelvis" pos="{_f(0, 0, hip_h)}" childclass="pharl_body"><freejoint name="root"/>'
        f'<site name="pelvis" size="0.01"/>'
        + geom("pelvis", f'type="capsule" fromto="{_f(0, -hw["pelvis"], 0.02 * H, 0, hw["pelvis"], 0.02 * H)}" size="{r["pelvis"]:.4g}"')
        + f'<body name="abdomen" pos="{_f(0, 0, L["pelvis"])}">{joints_of("abdomen")}'
        f'<site name="spine" pos="{_f(0, 0, 0.5 * L["abdomen"])}" size="0.01"/>'
        + geom("abdomen", f'type="capsule" fromto="{_f(0, -hw["abdomen"], 0.5 * L["abdomen"], 0, hw["abdomen"], 0.5 * L["abdomen"])}" size="{r["abdomen"]:.4g}"')
        + f'<body name="thorax" pos="{_f(0, 0, L["abdomen"])}">{joints_of("thorax")}'
        f'<site name="thorax" pos="{_f(0, 0, L["thorax"])}" size="0.01"/>'
        + geom("thorax", f'type="capsule" fromto="{_f(0, -hw["thorax"], 0.55 * L["thorax"], 0, hw["thorax"], 0.55 * L["thorax"])}" size="{r["thorax"]:.4g}"')
        + f'<body name="head" pos="{_f(0, 0, L["thorax"] + NECK_GAP * H)}">{joints_of("head")}'
        f'<site name="neck" pos="{_f(0.02 * H, 0, 0.04 * H)}" size="0.01"/>'
        f'<site name="head" pos="{_f(0.01 * H, 0, head_c)}" size="0.01"/>'
        + geom("head", f'type="capsule" fromto="{_f(0, 0, 0, 0, 0, 0.04 * H)}" size="{0.025 * H:.4g}"', 0.1, "neck")
        + geom("head", f'type="sphere" pos="{_f(0.01 * H, 0, head_c)}" size="{r["head"]:.4g}"', 0.9, "head")
        + "</body>" + arm("l", 1) + arm("r", -1) + "</body></body>"
        + leg("l", 1) + leg("r", -1) + "</body>")

    act = []
    for j in JOINT_NAMES:
        fr = FORCE_PER_KGM[JOINT_CLASS[j]] * kgm
        act.append(f'<position name="{j}" joint="{j}" kp="{kp[j]:.5g}" kv="{KV_RATIO * kp[j]:.5g}" '
                   f'ctrlrange="{_CTRLRANGE[j]}" forcerange="{-fr:.5g} {fr:.5g}"/>')
    lengths = {k: L[k] for k in ("head", "thorax", "abdomen", "pelvis", "upper_arm", "forearm", "hand",
                                 "thigh", "shank", "foot")}
    return HumanoidSpec(stature=H, mass=M, sex=sex, segment_lengths=lengths, segment_masses=seg_mass,
                        body_xml=body_xml, actuator_xml="\n".join(act), sensor_xml=_SENSOR_XML,
                        contact_xml="", default_xml=_DEFAULT_XML, hip_height=hip_h, kp=kp)


def compose_model_xml(spec: HumanoidSpec, worldbody_xml: str = DEFAULT_FLOOR, asset_xml: str = "",
                      timestep: float = 0.002, friction: float = 1.0, solref_timeconst: float = 0.02,
                      visual_xml: str = "") -> str:
    """Full MJCF: the scene's ``worldbody_xml`` (static environment geoms), the standing humanoid, a mocap
    ``support`` body with a soft, initially inactive weld ``support`` to the pelvis, actuators, sensors."""
    if asset_xml and "<asset" not in asset_xml:
        asset_xml = f"<asset>{asset_xml}</asset>"
    hip = spec.hip_height
    return f"""<mujoco model="pharl_humanoid">
<compiler angle="radian" autolimits="true"/>
<option timestep="{timestep:g}" integrator="implicitfast" cone="pyramidal"/>
{visual_xml}
<default><geom friction="{friction:g} 0.005 0.0001" solref="{solref_timeconst:g} 1"/>{spec.default_xml}</default>
{asset_xml}
<worldbody>
{worldbody_xml}
<body name="support" mocap="true" pos="0 0 {hip:.5g}"/>
{spec.body_xml}
</worldbody>
<contact>{spec.contact_xml}</contact>
<equality><weld name="support" body1="support" body2="pelvis" relpose="0 0 0 1 0 0 0" active="false" solref="0.04 1"/></equality>
<actuator>
{spec.actuator_xml}
</actuator>
<sensor>
{spec.sensor_xml}
</sensor>
</mujoco>"""


def load_model(xml: str):
    """Compile MJCF text into an ``mujoco.MjModel``."""
    import mujoco

    return mujoco.MjModel.from_xml_string(xml)


def _sensor_names(model) -> list[str]:
    """Every sensor's name in id order ("" where unnamed)."""
    import mujoco

    name = mujoco.mj_id2name
    kind = mujoco.mjtObj.mjOBJ_SENSOR
    return [name(model, kind, i) or "" for i in range(model.nsensor)]


def sensor_bodies(model) -> list[str]:
    """Bodies that carry contact sensors, in sensor order (the columns of :func:`contact_normal_forces`)."""
    return [nm[3:] for nm in _sensor_names(model) if nm.startswith("cf_")]


@dataclass
class SensorLayout:
    """Column indices into ``data.sensordata`` for the per-body sensors."""

    bodies: list
    net: np.ndarray      # (n_bodies, 3) indices of the net contact force, world frame (the force the body
    #                      exerts on the environment: negate it for the force on the body)
    normal: np.ndarray   # (n_bodies, 4) indices of per-contact normal forces
    vel: np.ndarray      # (n_bodies, 3) indices of body CoM linear velocity


def sensor_layout(model) -> SensorLayout:
    """Locate the per-body contact and velocity sensors of a composed model."""
    names = _sensor_names(model)
    bodies = [nm[3:] for nm in names if nm.startswith("cf_")]
    ids = {}
    for i, nm in enumerate(names):
        ids.setdefault(nm, i)                       # mj_name2id: the first sensor of that name
    adr = model.sensor_adr

    def cols(prefix, offsets):    # (n_bodies, len(offsets)) sensordata columns of sensor ``prefix + body``
        if not bodies:
            return np.array([], dtype=np.int64)
        first = np.array([int(adr[ids.get(prefix + b, -1)]) for b in bodies], dtype=np.int64)  # -1: as mj_name2id
        return first[:, None] + np.array(offsets, dtype=np.int64)

    return SensorLayout(bodies, cols("cf_", (0, 1, 2)), cols("cn_", (0, 3, 6, 9)), cols("v_", (0, 1, 2)))


def contact_normal_forces(model, data, layout: SensorLayout | None = None) -> np.ndarray:
    """Per-body normal contact force against the environment (N), shape (n_bodies,)."""
    lay = layout or sensor_layout(model)
    return data.sensordata[lay.normal].sum(axis=1)


def site_positions(model, data, ids: np.ndarray | None = None) -> np.ndarray:
    """World positions of the 17 Human3.6M joint sites, shape (17, 3), after mj_kinematics / mj_step.

    ``ids``: :func:`h36m_site_ids` of ``model``, when a loop calls this for every frame (the name look-ups
    are most of its cost)."""
    if ids is None:
        ids = _site_ids(model)
    return np.array(data.site_xpos[ids])


def h36m_site_ids(model) -> np.ndarray:
    """Site ids of the 17 Human3.6M joints (:data:`H36M_JOINTS` order) in a :func:`build_humanoid` model."""
    return _site_ids(model)


def _site_ids(model) -> np.ndarray:
    import mujoco

    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in H36M_JOINTS])
    if (ids < 0).any():
        raise ValueError("model lacks the Human3.6M sites (was it built by build_humanoid?)")
    return ids


def actuator_ids(model) -> dict:
    """Joint name -> actuator index (actuators are named after their joints)."""
    import mujoco

    return {j: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in JOINT_NAMES}
