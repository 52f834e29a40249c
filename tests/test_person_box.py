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
