"""SimFall's looks (pharl_lib.simfall.looks): each lever draws from its own stream, the render-only levers leave
the simulation bit for bit as it is, and the defaults draw the scenes SimFall always drew."""
import dataclasses

import numpy as np
import pytest

from pharl_lib import seeding
from pharl_lib.config import ConfigError, load_config
from pharl_lib.simfall import looks as LK
from pharl_lib.simfall.generate import render_task, simulate_task
from pharl_lib.simfall.tasks import plan_tasks, sample_task

RENDER_ONLY = {"people": "everyday", "textures": "patterned", "lighting": "varied", "degrade": "video"}


def _tasks(n=3):
    cfg = load_config("cpu")
    tasks = plan_tasks(cfg)
    return [t for t in tasks if t["domain"] == "gmdcsa24"][:n]


def test_default_looks_draw_the_v1_scene_and_scenario():
    for t in _tasks(2):
        a, sa = sample_task(t, 0, 128, 6.0, 0)
        b, sb = sample_task(t, 0, 128, 6.0, 0, look={})
        assert a.asset_xml == b.asset_xml and a.worldbody_xml == b.worldbody_xml and a.meta == b.meta
        assert dataclasses.asdict(sa) == dataclasses.asdict(sb) and not b.textures


def test_render_only_levers_leave_the_world_and_the_simulation_as_they_are():
    """People, textures, lighting and camera processing change how a trajectory looks, not what happens in
    it: the camera, the scenario's script and the simulated joints and contacts are bit for bit the same."""
    for t in _tasks(2):
        s0, sc0, r0, *_ = simulate_task(t, 0, 128, 6.0, 0.002, 3)
        s1, sc1, r1, *_ = simulate_task(t, 0, 128, 6.0, 0.002, 3, look=RENDER_ONLY)
        assert s0.meta["camera"] == s1.meta["camera"] and s0.area == s1.area and s0.furniture == s1.furniture
        d0, d1 = dataclasses.asdict(sc0), dataclasses.asdict(sc1)
        assert {k: v for k, v in d0.items() if k not in ("rgba", "girth")} == \
            {k: v for k, v in d1.items() if k not in ("rgba", "girth")}
        assert d1["girth"] >= 1.0 and d1["rgba"] != d0["rgba"]
        np.testing.assert_array_equal(np.asarray(r0.joints), np.asarray(r1.joints))
        assert r0.contacts == r1.contacts
        assert s1.textures and "fitting_door" in s1.worldbody_xml


def test_a_lever_draws_from_its_own_stream():
    """Turning textures on does not move what the lighting lever draws, and vice versa."""
    t = _tasks(1)[0]
    lit, _ = sample_task(t, 0, 128, 6.0, 0, look={"lighting": "varied"})
    both, _ = sample_task(t, 0, 128, 6.0, 0, look={"lighting": "varied", "textures": "patterned"})
    assert lit.meta["headlight"] == both.meta["headlight"]
    tex, _ = sample_task(t, 0, 128, 6.0, 0, look={"textures": "patterned"})
    for name, img in tex.textures.items():
        np.testing.assert_array_equal(img, both.textures[name])


def test_the_matched_camera_is_level_and_looks_down_as_measured():
    for t in _tasks(3):
        scene, _ = sample_task(t, 0, 128, 6.0, 0, look={"camera": "matched"})
        cam = scene.meta["camera"]
        assert cam["mode"] == "level"
        assert 0.85 <= cam["pos"][2] <= 1.35
        horiz = np.linalg.norm(np.subtract(cam["target"][:2], cam["pos"][:2]))
        pitch = np.degrees(np.arctan2(cam["pos"][2] - cam["target"][2], horiz))
        assert 3.5 <= pitch <= 12.5
        aspect = scene.width / scene.height
        hfov = 2 * np.degrees(np.arctan(np.tan(np.radians(cam["fovy"]) / 2) * aspect))
        assert 54.9 <= hfov <= 65.1


def test_patterned_textures_reach_the_rendered_frames():
    t = _tasks(1)[0]
    s0, _, r0, *_ = simulate_task(t, 0, 64, 6.0, 0.002, 3)
    s1, _, r1, *_ = simulate_task(t, 0, 64, 6.0, 0.002, 3, look={"textures": "patterned"})
    f0, *_ = render_task(r0, s0)
    f1, *_ = render_task(r1, s1)
    assert f0.shape == f1.shape and not np.array_equal(f0[0], f1[0])


def test_degrade_video_is_seeded_and_keeps_the_frames_shape():
    frames = seeding.rng(0, "frames").integers(0, 255, (3, 24, 32, 3), dtype=np.uint8)
    a, sa = LK.degrade_video(frames, seeding.rng(1, "d"))
    b, sb = LK.degrade_video(frames, seeding.rng(1, "d"))
    assert a.shape == frames.shape and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert sa == sb and 35 <= sa["jpeg_quality"] <= 80 and not np.array_equal(a, frames)


def test_everyday_people_are_drawn_per_subject():
    p1 = LK.everyday_person(LK.look_rng(0, "people", "gmdcsa24", 3))
    p2 = LK.everyday_person(LK.look_rng(0, "people", "gmdcsa24", 3))
    assert p1 == p2 and 1.0 <= p1["girth"] <= 1.3 and set(p1["rgba"]) == {"skin", "shirt", "pants", "shoes"}


def test_unknown_looks_are_refused_naming_the_field():
    with pytest.raises(ConfigError, match="simfall.textures"):
        load_config("cpu", {"simfall": {"textures": "marble"}})
    with pytest.raises(ConfigError, match="clips.person_source"):
        load_config("cpu", {"clips": {"person_source": "oracle"}})
