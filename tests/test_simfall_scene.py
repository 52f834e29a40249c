"""SimFall scenes and rendering: every domain compiles and renders, deterministically."""
import math

import numpy as np
import pytest

import pharl_lib  # noqa: F401
import mujoco
from pharl_lib.physics.render import FrameRenderer, visual_xml
from pharl_lib.simfall.camera_noise import add_camera_noise
from pharl_lib.simfall.framing import PATH_AHEAD, PATH_BEHIND, free_run, rect_dist
from pharl_lib.simfall.scene import DOMAINS, Scene, sample_scene, scene_xml
from pharl_lib.seeding import rng

# a stand-in person (the real humanoid comes from pharl_lib.physics.humanoid)
BODY = ('<body name="person" pos="{x} {y} 1.0"><freejoint/>'
        '<geom type="capsule" size="0.12 0.3" rgba="0.8 0.5 0.4 1"/>'
        '<geom type="sphere" size="0.11" pos="0 0 0.5" rgba="0.9 0.7 0.6 1"/>'
        '<geom type="capsule" fromto="0 0 -0.3 0 0 -0.9" size="0.08" rgba="0.2 0.2 0.5 1"/></body>')


def _model(sc: Scene):
    xml = scene_xml(sc, BODY.format(x=sc.area[0], y=sc.area[1]), visual_xml(sc.width, sc.height, sc))
    return mujoco.MjModel.from_xml_string(xml)


def _render(sc: Scene, n=3):
    m = _model(sc)
    d = mujoco.MjData(m)
    qpos = np.repeat(d.qpos[None], n, 0)
    qpos[:, 2] -= np.linspace(0, 0.5, n)               # the figure sinks: frames differ
    with FrameRenderer(m, sc.width, sc.height, headlight=sc.meta["headlight"]) as fr:
        frames = fr.render_trajectory(d, qpos)
        single = fr.render_qpos(d, qpos[-1])
    return frames, single


@pytest.mark.parametrize("domain", sorted(DOMAINS))
def test_every_domain_renders(domain):
    for i in range(3):
        sc = sample_scene(domain, 64, rng(0, domain, i))
        assert sc.domain == domain and sc.fps in (DOMAINS[domain]["fps"], DOMAINS[domain].get("night_fps"))
        assert sc.width == 64 and sc.height % 2 == 0
        assert any(sc.height == round(64 * b / a / 2) * 2 for a, b in DOMAINS[domain]["aspects"])
        frames, single = _render(sc)
        assert frames.shape == (3, sc.height, sc.width, 3) and frames.dtype == np.uint8
        assert frames.std() > 5, f"{domain}: near-constant frame"
        np.testing.assert_array_equal(single, frames[-1])   # both paths give the same picture
        assert not np.array_equal(frames[0], frames[-1])


def test_scene_contract():
    sc = sample_scene("gmdcsa24", 64, rng(3, "x"))
    m = _model(sc)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "cam") >= 0
    assert m.nlight >= 1
    # furniture geoms are world geoms that collide; the ceiling does not
    for name, f in sc.furniture.items():
        assert f["type"] in ("chair", "bed", "sofa", "table")
        assert len(f["pos"]) == 3 and len(f["size"]) == 3 and isinstance(f["yaw"], float)
        assert rect_dist(np.array(sc.area[:2]), np.array(f["pos"][:2]), f["yaw"], f["size"][:2]) >= 0.3
        gids = [g for g in range(m.ngeom) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(name + "_")]
        assert gids and all(m.geom_bodyid[g] == 0 and m.geom_contype[g] for g in gids)
    assert sc.lighting in ("day", "night") and sc.camera_noise > 0
    # gmdcsa24 rooms have a bed, night scenes are dim and noisier, and have a lower frame rate
    scenes = [sample_scene("gmdcsa24", 64, rng(0, "g", i)) for i in range(30)]
    assert sum("bed" in [f["type"] for f in s.furniture.values()] for s in scenes) >= 25
    night = [s for s in scenes if s.lighting == "night"]
    day = [s for s in scenes if s.lighting == "day"]
    assert night and day
    assert min(s.camera_noise for s in night) > max(s.camera_noise for s in day)
    assert all(s.fps == 15.0 for s in night) and all(s.fps == 30.0 for s in day)
    # urfd: the camera is about 1 m high and looks parallel to the floor
    for i in range(5):
        cam = sample_scene("urfd", 64, rng(0, "u", i)).meta["camera"]
        assert 0.85 <= cam["pos"][2] <= 1.15 and abs(cam["target"][2] - cam["pos"][2]) < 0.25
    # le2i: high corner camera looking down
    for i in range(5):
        cam = sample_scene("le2i", 64, rng(0, "l", i)).meta["camera"]
        assert cam["pos"][2] > 2.2 and cam["target"][2] < 1.0


def test_scene_and_render_deterministic():
    a = sample_scene("le2i", 64, rng(7, "le2i", 1))
    b = sample_scene("le2i", 64, rng(7, "le2i", 1))
    c = sample_scene("le2i", 64, rng(8, "le2i", 1))
    assert a == b and a != c
    fa, _ = _render(a)
    fb, _ = _render(b)
    np.testing.assert_array_equal(fa, fb)
    # the room can be held fixed (one synthetic subject) while the camera varies
    r1 = sample_scene("caucafall", 64, rng(1), room_rng=rng(5, "room"))
    r2 = sample_scene("caucafall", 64, rng(2), room_rng=rng(5, "room"))
    assert r1.asset_xml == r2.asset_xml and r1.meta["room_half"] == r2.meta["room_half"]
    assert r1.meta["camera"] != r2.meta["camera"]


def test_camera_noise():
    sc = sample_scene("urfd", 64, rng(0))
    frames, _ = _render(sc, n=4)
    n1 = add_camera_noise(frames, rng(1), 0.02)
    n2 = add_camera_noise(frames, rng(1), 0.02)
    assert n1.shape == frames.shape and n1.dtype == np.uint8
    np.testing.assert_array_equal(n1, n2)
    diff = n1.astype(float) - frames
    assert 1.0 < diff.std() < 15.0
    dim = (frames * 0.3).astype(np.uint8)
    night = add_camera_noise(dim, rng(1), 0.07, night=True)
    assert night.mean() > dim.mean() * 1.4                     # night gain lifts the dim image
    assert (night.astype(float) - dim).std() > diff.std()      # and is noisier
    assert add_camera_noise(frames[0], rng(2), 0.02).shape == frames[0].shape
    assert add_camera_noise(frames, rng(3), 0.02, chunk=1).shape == frames.shape


def test_renderer_rejects_missing_camera():
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="1"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="no camera named"):
        FrameRenderer(m, 32, 24)


def test_scene_composes_with_humanoid():
    from pharl_lib.physics import humanoid as hm
    sc = sample_scene("caucafall", 64, rng(0, "hum"))
    xml = hm.compose_model_xml(hm.build_humanoid(1.7, 70.0, "female"), sc.worldbody_xml, sc.asset_xml,
                               visual_xml=visual_xml(sc.width, sc.height, sc))
    m = hm.load_model(xml)
    d = mujoco.MjData(m)
    q = m.qpos0.copy()
    q[:2] = sc.area[:2]
    with FrameRenderer(m, sc.width, sc.height, headlight=sc.meta["headlight"]) as fr:
        f = fr.render_qpos(d, q)
    assert f.shape == (sc.height, sc.width, 3) and f.std() > 5
    # the standing humanoid touches the floor only (furniture is kept clear of the start area)
    mujoco.mj_forward(m, d)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    others = {int(g) for c in d.contact[:d.ncon] for g in (c.geom1, c.geom2)} - {floor}
    assert all(m.geom_bodyid[g] != 0 for g in others)


def test_fast_renderer_matches_mujoco_renderer():
    """The shared-context renderer gives the same pixels as the plain mujoco.Renderer reference."""
    sc = sample_scene("urfd", 64, rng(4))
    m = _model(sc)
    d = mujoco.MjData(m)
    with FrameRenderer(m, sc.width, sc.height, headlight=sc.meta["headlight"]) as fr:
        fast = fr.render_qpos(d, m.qpos0)
    ref_r = mujoco.Renderer(m, sc.height, sc.width)
    try:
        ref_r.update_scene(d, camera="cam")
        for f in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
            ref_r.scene.flags[f] = False
        ref = ref_r.render()
    finally:
        ref_r.close()
    np.testing.assert_array_equal(fast, ref)


def _project(m, d, point):
    """Normalised image coordinates (u, v in [-1, 1] inside the frame) of a world point seen by camera cam."""
    cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "cam")
    mujoco.mj_forward(m, d)
    R = d.cam_xmat[cid].reshape(3, 3)
    p = R.T @ (np.asarray(point) - d.cam_xpos[cid])        # camera frame: looks along -z
    tan = math.tan(math.radians(m.cam_fovy[cid]) / 2)
    return p[0] / (-p[2] * tan), p[1] / (-p[2] * tan), -p[2]


def test_aim_camera_keeps_furniture_in_view():
    from pharl_lib.simfall.scene import aim_camera, focus_point
    checked = 0
    for domain in sorted(DOMAINS):
        for i in range(4):
            sc = sample_scene(domain, 64, rng(0, "aim", domain, i))
            m = _model(sc)
            u, v, depth = _project(m, mujoco.MjData(m), [sc.area[0], sc.area[1], 0.6])
            assert depth > 0 and abs(u) < 1 and abs(v) < 1        # the start area is in view
            for name in sc.furniture:
                fp = focus_point(sc, name)
                aim_camera(sc, *fp)
                m = _model(sc)
                u, v, depth = _project(m, mujoco.MjData(m), [fp[0], fp[1], 0.6])
                assert depth > 1.0 and abs(u) < 0.5 and abs(v) < 0.8, (domain, i, name)
                checked += 1
    assert checked > 20
    assert focus_point(sc, None) is None


def test_start_leaves_room_to_walk_and_fall():
    """Along the chosen heading the start has room (walls, furniture) for the scenario's path, most of the time."""
    ok = n = 0
    for domain in sorted(DOMAINS):
        for i in range(10):
            sc = sample_scene(domain, 64, rng(0, "path", domain, i))
            x, y, h = sc.area
            u = np.array([math.cos(h), math.sin(h)])
            fps = [(np.array(f["pos"][:2]), f["yaw"], f["size"][:2]) for f in sc.furniture.values()]
            hx, hy = sc.meta["room_half"]
            ahead = free_run(np.array([x, y]), u, hx, hy, fps, wall_margin=0.3, furn_margin=0.2)
            behind = free_run(np.array([x, y]), -u, hx, hy, fps, wall_margin=0.3, furn_margin=0.2)
            ok += ahead >= PATH_AHEAD - 0.5 and behind >= PATH_BEHIND - 0.5
            n += 1
    assert ok >= 0.85 * n, f"{ok}/{n}"


def test_project_points_matches_rendered_pixels():
    from pharl_lib.physics.render import in_view_fraction, project_points
    sc = sample_scene("le2i", 128, rng(2, "proj"))
    x, y, _ = sc.area
    marker = f'<geom type="sphere" size="0.08" pos="{x + 0.3} {y - 0.2} 1.2" rgba="1 0 0 1" contype="0" conaffinity="0"/>'
    xml = scene_xml(sc, marker, visual_xml(sc.width, sc.height, sc))
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    with FrameRenderer(m, sc.width, sc.height) as fr:
        img = fr.render_qpos(d, m.qpos0).astype(int)
    red = (img[..., 0] > 120) & (img[..., 1] < 60) & (img[..., 2] < 60)
    assert red.sum() > 3
    rows, cols = np.nonzero(red)
    col, row, depth = project_points(m, d, np.array([x + 0.3, y - 0.2, 1.2]), sc.width, sc.height)
    assert depth > 0 and abs(col - (cols.mean() + 0.5)) < 1.5 and abs(row - (rows.mean() + 0.5)) < 1.5
    pts = np.array([[[x, y, 1.0]], [[x + 100.0, y, 1.0]]])
    assert in_view_fraction(m, d, pts, sc.width, sc.height) == 0.5


def _plain_camera_noise(frames, g, level, night=False, chunk=64):
    """The camera model computed plainly, a whole chunk of (T, H, W, 3) frames per numpy expression: the
    reference :func:`add_camera_noise`'s blocked, channel-planar loop must match bit for bit."""
    def blur3(x, axis, w):
        idx = lambda a, b: tuple(slice(a, b) if k == axis else slice(None) for k in range(x.ndim))  # noqa: E731
        y = x * np.float32(1 - 2 * w)
        wf = np.float32(w)
        y[idx(1, None)] += wf * x[idx(None, -1)]
        y[idx(None, -1)] += wf * x[idx(1, None)]
        y[idx(0, 1)] += wf * x[idx(0, 1)]
        y[idx(-1, None)] += wf * x[idx(-1, None)]
        return y

    single = frames.ndim == 3
    x_all = frames[None] if single else frames
    t_all, h, w, _ = x_all.shape
    level = float(max(level, 0.0))
    blur = float(g.uniform(0.12, 0.22))
    if night:
        gain, sat = float(g.uniform(1.8, 2.6)), float(g.uniform(0.1, 0.35))
        tint = np.array([0.92, 0.97, 1.08], dtype=np.float32) * np.float32(gain)
    else:
        gain = 1.0
    fixed = g.normal(0.0, 0.25 * level * gain, (h, w, 1)).astype(np.float32)
    amp = np.float32(level * gain ** 0.5)
    hh, ww = (h // 2) * 2, (w // 2) * 2
    out = np.empty_like(x_all)
    for s in range(0, t_all, chunk):
        x = x_all[s:s + chunk].astype(np.float32) * np.float32(1.0 / 255.0)
        t = len(x)
        x = blur3(blur3(x, 1, blur), 2, blur)
        if night:
            grey = (x[..., 0:1] + x[..., 1:2] + x[..., 2:3]) * np.float32(1 / 3)
            x = ((x - grey) * np.float32(sat) + grey) * tint
        x = x * (1.0 + g.normal(0.0, 0.01, (t, 1, 1, 1))).astype(np.float32)
        sigma = np.sqrt(np.clip(x, 0.0, 1.0) + np.float32(0.5)) * amp
        z = g.standard_normal((t, h, w, 3), dtype=np.float32) * np.float32(0.45)
        z = z + np.float32(0.8) * g.standard_normal((t, h, w, 1), dtype=np.float32)
        x = x + sigma * z + fixed
        if hh and ww:
            v = x[:, :hh, :ww]
            y = (v[..., 0:1] + v[..., 1:2] + v[..., 2:3]) * np.float32(1 / 3)
            c = (v - y).reshape(t, hh // 2, 2, ww // 2, 2, 3)
            cm = c.mean(axis=(2, 4), keepdims=True)
            x[:, :hh, :ww] = (y.reshape(t, hh // 2, 2, ww // 2, 2, 1) + cm).reshape(t, hh, ww, 3)
        out[s:s + chunk] = np.clip(x * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)
    return out[0] if single else out


@pytest.mark.parametrize("shape", [(70, 49, 65, 3), (5, 2, 3, 3), (3, 1, 1, 3), (66, 24, 32, 3), (40, 24, 30, 3)])
def test_camera_noise_is_bit_identical_to_the_plain_computation(shape):
    frames = rng(0, "noise-frames", *shape).integers(0, 256, shape, dtype=np.uint8)
    for night in (False, True):
        for level, chunk in ((0.02, 64), (0.08, 7), (0.0, 64)):
            fast = add_camera_noise(frames, rng(5, *shape), level, night=night, chunk=chunk)
            plain = _plain_camera_noise(frames, rng(5, *shape), level, night=night, chunk=chunk)
            np.testing.assert_array_equal(fast, plain)
    np.testing.assert_array_equal(add_camera_noise(frames[0], rng(6), 0.03, night=True),
                                  _plain_camera_noise(frames[0], rng(6), 0.03, night=True))
