"""Person track by background subtraction, window crops, and the crop sampler."""
import numpy as np
import pytest

from pharl_lib.data.person_box import box_iou, crop_resize, track_person, window_crop_box
from pharl_lib.seeding import rng


def _video(T=40, H=96, W=128, noise=4.0, still=False, seed=0):
    """A textured static room with a 12x30 px 'person' walking right (or standing still); true boxes."""
    g = rng(seed, "video")
    room = (g.uniform(60, 200, (H, W, 3))).astype(np.float64)
    frames, boxes = [], []
    for t in range(T):
        f = room.copy()
        x0 = 20 if still else 10 + 2 * t
        y0 = 50
        f[y0:y0 + 30, x0:x0 + 12] = [30, 160, 40]
        f += g.normal(0, noise, f.shape)
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
        boxes.append([x0, y0, x0 + 12, y0 + 30])
    return np.stack(frames), np.array(boxes, float)


def test_track_follows_a_moving_person():
    frames, truth = _video()
    tr = track_person(frames)
    assert tr["found"].mean() > 0.95
    assert np.median(box_iou(tr["boxes"], truth)) > 0.8


def test_empty_room_finds_nobody_and_falls_back_to_the_frame():
    frames, _ = _video()
    room = np.repeat(frames[:1], 30, axis=0)
    tr = track_person(room)
    assert not tr["found"].any()
    assert np.allclose(tr["boxes"], [0, 0, 128, 96])


def test_frames_without_a_blob_take_the_nearest_detection():
    frames, truth = _video(T=30)
    empty = np.median(frames, axis=0).astype(np.uint8)          # the walker never stays: the empty room
    frames[10:13] = empty                                        # the person is lost for three frames
    tr = track_person(frames)
    assert not tr["found"][10:13].any() and tr["found"][[9, 13]].all()
    assert np.array_equal(tr["boxes"][10], tr["boxes"][9])       # nearest detected frame (9 is nearer)
    assert np.array_equal(tr["boxes"][12], tr["boxes"][13])
    assert np.median(box_iou(tr["boxes"][tr["found"]], truth[tr["found"]])) > 0.8


def test_bad_frames_are_refused():
    with pytest.raises(ValueError, match="uint8 frames"):
        track_person(np.zeros((4, 8, 8), np.uint8))


def test_window_crop_box_has_the_clip_aspect_and_contains_the_boxes():
    boxes = np.array([[40, 30, 52, 60], [44, 40, 70, 62]], float)
    c = window_crop_box(boxes, (128, 96), aspect=4 / 3, margin=0.25, min_frac=0.35)
    w, h = c[2] - c[0], c[3] - c[1]
    assert w / h == pytest.approx(4 / 3)
    assert c[0] <= 40 and c[1] <= 30 and c[2] >= 70 and c[3] >= 62
    assert 0 <= c[0] and c[2] <= 128 and 0 <= c[1] and c[3] <= 96          # shifted inside the frame
    tiny = window_crop_box(np.array([[60, 40, 61, 41]], float), (128, 96), 4 / 3, 0.25, 0.35)
    assert tiny[3] - tiny[1] == pytest.approx(0.35 * 96)                     # never below min_frac


def test_crop_resize_of_the_whole_frame_is_a_plain_resize():
    import cv2

    frames, _ = _video(T=1)
    f = frames[0]
    a = crop_resize(f, np.array([0, 0, 128, 96]), (64, 48))
    b = cv2.resize(f, (64, 48), interpolation=cv2.INTER_AREA)               # a 2x shrink is a 2x2 mean
    assert a.shape == (48, 64, 3)
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
    same = crop_resize(f, np.array([0, 0, 128, 96]), (128, 96))              # identity box, same size
    assert np.array_equal(same, f)


def test_box_iou_known_values():
    assert box_iou([0, 0, 2, 2], [0, 0, 2, 2]) == pytest.approx(1.0)
    assert box_iou([0, 0, 2, 2], [1, 0, 3, 2]) == pytest.approx(2 / 6)
    assert box_iou([0, 0, 1, 1], [2, 2, 3, 3]) == 0.0


def test_window_box_features_see_a_person_lie_down():
    from pharl_lib.data.person_box import BOX_FEATURES, window_box_features

    T, H = 40, 100.0
    boxes = np.zeros((T, 4))
    boxes[:20] = [40, 20, 60, 90]                    # standing: 20 wide, 70 tall
    frac = np.linspace(0, 1, 10)
    boxes[20:30] = np.c_[40 - 30 * frac, 20 + 55 * frac, 60 + 10 * frac, np.full(10, 90)]   # falling
    boxes[30:] = [10, 75, 70, 90]                    # lying: 60 wide, 15 tall
    f = window_box_features(boxes, [0, 20, 30], [20, 30, 40], H)
    col = {n: f[:, i] for i, n in enumerate(BOX_FEATURES)}
    assert f.shape == (3, len(BOX_FEATURES))
    assert col["height"][0] == pytest.approx(0.7) and col["height"][2] == pytest.approx(0.15)
    assert col["aspect"][2] > 3 > col["aspect"][0]
    assert col["height_change"][1] < 0 and col["height_change"][0] == 0
    assert col["max_drop"][1] == pytest.approx(55 / 9 / H)   # the top falls 55 px over 9 frame steps


def _plain_track_person(frames, k_noise=4.0, min_threshold=12.0, min_area_frac=0.001):
    """track_person written plainly: np.median for the background and the threshold, one (T, h, w)
    difference array summed over the channel axis. The library's must give the same output exactly."""
    import cv2

    import pharl_lib.data.person_box as pb

    T, H, W, _ = frames.shape
    sc = pb._detect_scale(W)
    small = frames if sc >= 1.0 else np.stack([cv2.resize(f, (max(1, round(W * sc)), max(1, round(H * sc))),
                                                          interpolation=cv2.INTER_AREA) for f in frames])
    h, w = small.shape[1:3]
    pick = np.unique(np.linspace(0, T - 1, min(T, pb.MEDIAN_FRAMES)).round().astype(int))
    bg = np.median(small[pick], axis=0).astype(np.int16)
    diffs = np.abs(small.astype(np.int16) - bg).sum(axis=3)
    threshold = max(min_threshold, k_noise * float(np.median(diffs[pick])))
    kernel = np.ones((3, 3), np.uint8) if w >= 96 else None
    min_area = max(4, int(min_area_frac * h * w))
    boxes, found, area = np.zeros((T, 4)), np.zeros(T, bool), np.zeros(T)
    for t in range(T):
        mask = (diffs[t] > threshold).astype(np.uint8)
        if kernel is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        n, _, st, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1 or st[1:, cv2.CC_STAT_AREA].max() < min_area:
            continue
        areas = st[1:, cv2.CC_STAT_AREA]
        keep = st[1:][areas >= max(min_area, areas.max() / 3.0)]
        boxes[t] = np.array([keep[:, 0].min(), keep[:, 1].min(), (keep[:, 0] + keep[:, 2]).max(),
                             (keep[:, 1] + keep[:, 3]).max()], float) / sc
        found[t] = True
        area[t] = float(keep[:, 4].sum()) / (sc * sc)
    if not found.any():
        boxes[:] = [0.0, 0.0, float(W), float(H)]
        return {"boxes": boxes, "found": found, "area": area, "threshold": threshold}
    idx = np.flatnonzero(found)
    near = idx[np.clip(np.searchsorted(idx, np.arange(T)), 0, len(idx) - 1)]
    prev = idx[np.clip(np.searchsorted(idx, np.arange(T)) - 1, 0, len(idx) - 1)]
    src = np.where(found, np.arange(T), np.where(np.abs(prev - np.arange(T)) < np.abs(near - np.arange(T)), prev, near))
    boxes = boxes[src]
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, W)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, H)
    return {"boxes": boxes, "found": found, "area": area, "threshold": threshold}


@pytest.mark.parametrize("T,H,W,still", [(40, 96, 128, False), (7, 96, 128, False), (1, 48, 64, False),
                                          (33, 240, 400, False), (70, 96, 128, True)])
def test_track_person_is_identical_to_the_plain_computation(T, H, W, still):
    frames, _ = _video(T=T, H=H, W=W, still=still, seed=T)
    fast, plain = track_person(frames), _plain_track_person(frames)
    assert fast.keys() == plain.keys() and fast["threshold"] == plain["threshold"]
    for k in ("boxes", "found", "area"):
        np.testing.assert_array_equal(fast[k], plain[k])
    empty = np.repeat(frames[:1], 5, axis=0)                                   # nobody moves
    np.testing.assert_array_equal(track_person(empty)["boxes"], _plain_track_person(empty)["boxes"])


def test_exact_medians_of_the_person_track():
    import pharl_lib.data.person_box as pb

    g = rng(0, "medians")
    for n in (1, 2, 5, 64, 63):
        x = g.integers(0, 256, (n, 9, 11, 3), dtype=np.uint8)
        np.testing.assert_array_equal(pb._pixel_median(x), np.median(x, axis=0).astype(np.int16))
        d = g.integers(0, 766, (n, 9, 11)).astype(np.int16)
        assert pb._median_nonneg_int(d) == float(np.median(d))
        assert pb._median_nonneg_int(d.astype(np.int64)) == float(np.median(d))


# ----------------------------------------------------------------------- boxes from a pose track's landmarks

def _landmarks(truth, K=33, seed=1):
    """Landmarks spread inside each true box (its corners among them), all visible."""
    g = rng(seed, "landmarks")
    T = len(truth)
    u = g.uniform(0, 1, (T, K, 2))
    u[:, 0], u[:, 1] = 0.0, 1.0                                   # two landmarks on opposite corners
    xy = truth[:, None, :2] + u * (truth[:, None, 2:] - truth[:, None, :2])
    return xy.astype(np.float32), np.ones((T, K), np.float32)


def test_landmark_boxes_are_the_padded_landmark_extent():
    from pharl_lib.data.person_box import LANDMARK_PAD, landmark_boxes

    _, truth = _video(T=6)
    xy, vis = _landmarks(truth)
    det = np.ones(6, bool)
    det[2] = False
    xy[2] = np.nan
    lm = landmark_boxes(xy, vis, det, 128, 96)
    assert not lm["found"][2] and lm["found"][[0, 1, 3, 4, 5]].all()
    side = np.maximum(truth[:, 2] - truth[:, 0], truth[:, 3] - truth[:, 1])
    want = truth + LANDMARK_PAD * side[:, None] * np.array([-1, -1, 1, 1])
    want[:, [0, 2]] = want[:, [0, 2]].clip(0, 128)
    want[:, [1, 3]] = want[:, [1, 3]].clip(0, 96)
    np.testing.assert_allclose(lm["boxes"][lm["found"]], want[lm["found"]], atol=1e-4)


def test_landmarks_of_low_visibility_do_not_stretch_the_box():
    from pharl_lib.data.person_box import landmark_boxes

    _, truth = _video(T=3)
    xy, vis = _landmarks(truth)
    xy[:, 5] = [127.0, 1.0]                                       # a hallucinated landmark in a corner ...
    vis[:, 5] = 0.1                                               # ... that BlazePose is unsure of
    lm = landmark_boxes(xy, vis, np.ones(3, bool), 128, 96, pad=0.0)
    np.testing.assert_allclose(lm["boxes"], truth, atol=1e-4)


def test_merge_tracks_prefers_landmarks_then_background_then_the_nearest_frame():
    from pharl_lib.data.person_box import merge_tracks

    T = 7
    lm = {"boxes": np.tile([10.0, 10, 20, 40], (T, 1)), "found": np.array([1, 1, 0, 0, 0, 1, 1], bool)}
    bg = {"boxes": np.tile([0.0, 0, 30, 50], (T, 1)), "found": np.array([0, 0, 1, 0, 0, 0, 0], bool),
          "area": np.zeros(T)}
    m = merge_tracks(lm, bg)
    assert m["source"].tolist() == [2, 2, 1, 0, 0, 2, 2]
    assert m["found"].tolist() == [True, True, True, False, False, True, True]
    np.testing.assert_array_equal(m["boxes"][2], [0, 0, 30, 50])
    np.testing.assert_array_equal(m["boxes"][3], [0, 0, 30, 50])      # nearest found frame is 2
    np.testing.assert_array_equal(m["boxes"][4], [10, 10, 20, 40])    # nearest found frame is 5
    assert "area" in m


def test_video_crops_follow_the_pose_track_where_it_has_a_pose(tmp_path):
    from types import SimpleNamespace

    from pharl_lib.data.clips import fill_video_crops
    from pharl_lib.data.person_box import LANDMARK_PAD, window_crop_box
    from pharl_lib.video import iter_frames, write_video

    frames, truth = _video(T=30, noise=2.0)
    path = tmp_path / "v.mp4"
    write_video(path, frames, fps=30.0)
    ts = np.array([t for t, _ in iter_frames(path, lazy=True)])
    xy, vis = _landmarks(truth)
    # a pose box far from the moving "person": the crops must follow the landmarks, not the silhouette
    xy = xy + np.array([40.0, 0.0], np.float32)
    pose = SimpleNamespace(image=xy, visibility=vis, detected=np.ones(len(ts), bool), timestamps=ts)
    F, fps = 4, 4.0
    out = np.zeros((1, F, 48, 64, 3), np.uint8)
    crops, track = fill_video_crops(out, np.array([0]), np.array([0.0]), path, F, fps, (64, 48), 0.25, 0.35, pose=pose)
    assert (track["source"] == 2).all()
    from pharl_lib.data.windows import nearest_frames

    k = nearest_frames(ts - ts[0], np.arange(F) / fps)
    shifted = truth[k] + np.array([40.0, 0, 40, 0])
    side = np.maximum(shifted[:, 2] - shifted[:, 0], shifted[:, 3] - shifted[:, 1])
    lm_box = shifted + LANDMARK_PAD * side[:, None] * np.array([-1, -1, 1, 1])
    lm_box[:, [0, 2]] = lm_box[:, [0, 2]].clip(0, 128)
    lm_box[:, [1, 3]] = lm_box[:, [1, 3]].clip(0, 96)
    np.testing.assert_allclose(crops[0], window_crop_box(lm_box, (128, 96), 64 / 48, 0.25, 0.35), atol=0.5)
