"""Format-faithful miniature copies of the four public datasets (docs/datasets.md), built in tmp dirs.

Every documented quirk the readers handle appears here: Le2i doubled scene level, ``Lecture room``
spelling, ``Annotations_files`` typo, ``0/0`` and header-less annotation files, an orphan TXT; URFD
names with cam0/cam1, label CSVs without header (CRLF for ADLs, gaps, late start), duplicate copies;
CAUCAFall ``Subject.N`` (``Subject.10``), per-frame TXT labels with name mismatches, the AVI one frame
shorter than its PNGs; GMDCSA-24's CSV with the malformed ``Classes`` entries. Plus a corrupt video,
a truncated one and a duplicate file per dataset. Videos are tiny (32×24 or 64×24) with the frame
index coded in their pixels (see :func:`frames`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pharl_lib.video import write_video

W, H = 32, 24


def frames(n: int, w: int = W, h: int = H, seed: int = 0) -> np.ndarray:
    """RGB uint8 (n, h, w, 3): a smooth per-frame brightness ramp (frame k ≈ 8 k) so decoded frames
    are identifiable after lossy coding."""
    base = np.linspace(0, 40, w, dtype=np.float32)[None, :, None]
    out = np.empty((n, h, w, 3), dtype=np.uint8)
    for k in range(n):
        v = (8 * k + 20 + seed * 3) % 200
        out[k] = np.clip(base + v, 0, 255).astype(np.uint8)
    return out


def video(path: Path, n: int, fps: float, w: int = W, h: int = H, seed: int = 0) -> Path:
    write_video(path, frames(n, w, h, seed), fps)
    return path


def corrupt(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    return path


def truncated_avi(path: Path, n: int = 30, fps: float = 25.0) -> Path:
    """An AVI cut to 60 % of its bytes: OpenCV decodes a few frames, fewer than the header says."""
    noisy = np.random.default_rng(2).integers(0, 256, (n, H, W, 3), dtype=np.uint8)
    write_video(path, noisy, fps)
    b = path.read_bytes()
    path.write_bytes(b[: len(b) * 6 // 10])
    return path


# ----------------------------------------------------------------------------------------------- Le2i
def make_le2i(root: Path, doubled: bool = True) -> Path:
    """Le2i: Kaggle layout (``doubled``) or the official zip's."""
    def scene(name, inner=None):
        d = root / name
        return d / (inner or name) if doubled else d

    c1 = scene("Coffee_room_01")
    v1 = c1 / "Videos"
    a1 = c1 / "Annotation_files"
    a1.mkdir(parents=True, exist_ok=True)
    video(v1 / "video (1).avi", 30, 25)
    (a1 / "video (1).txt").write_text("5\n12\n1,1,0,0,0,0\n2,1,10,5,20,20\nbroken row\n3,2,11,5,21,20\n")
    video(v1 / "video (2).avi", 20, 25)
    (a1 / "video (2).txt").write_text("0\n0\n1,1,0,0,0,0\n")
    video(v1 / "video (3).avi", 20, 25)
    (a1 / "video (3).txt").write_text("1,1,72,58,132,170\n2,1,72,58,132,170\n")      # header-less
    corrupt(v1 / "video (4).avi")
    (a1 / "video (4).txt").write_text("3\n6\n")
    video(v1 / "video (6).avi", 20, 25)
    (a1 / "video (6).txt").write_text("10\n99\n1,1,0,0,0,0\n")                        # end beyond video
    (a1 / "video (7).txt").write_text("4\n9\n")                                        # orphan
    truncated_avi(v1 / "video (8).avi")
    (a1 / "video (8).txt").write_text("2\n4\n")
    video(v1 / "video (1) (1).avi", 30, 25)                                          # duplicate copy

    c2 = scene("Coffee_room_02")
    video(c2 / "Videos" / "video (49).avi", 25, 25)
    (c2 / "Annotations_files").mkdir(parents=True, exist_ok=True)                      # the extra "s"
    (c2 / "Annotations_files" / "video (49).txt").write_text("3\r\n8\r\n1,1,0,0,0,0\r\n")

    h1 = scene("Home_01")
    video(h1 / "Videos" / "video (1).avi", 20, 25)                                   # same N, other scene
    (h1 / "Annotation_files").mkdir(parents=True, exist_ok=True)
    video(h1 / "Videos" / "video (2).avi", 20, 25)
    (h1 / "Annotation_files" / "video (2).txt").write_text("4\n9\n")

    lr = scene("Lecture_room", "Lecture room") if doubled else root / "Lecture room"
    video(lr / "video (1).avi", 20, 25)                                              # no Videos/
    of = scene("Office")
    video(of / "video (1).avi", 20, 25)
    video(root / "Misc" / "clip.avi", 10, 25)                                        # unknown layout
    return root


# ----------------------------------------------------------------------------------------------- URFD
def _urfd_rows(seq: str, first: int, last: int, labels: dict, gaps=()) -> list[str]:
    rows = []
    for f in range(first, last + 1):
        if f in gaps:
            continue
        lab = -1
        for (a, b), v in labels.items():
            if a <= f <= b:
                lab = v
        rows.append(f"{seq},{f},{lab},3.1667,2.9098,0.55367,126.0258,1.0324,1899.5366,1055.9988,0.04731")
    return rows


def make_urfd(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    uw, uh = 64, 24                     # 8:3 like the 640x240 depth|rgb previews
    video(root / "fall-01-cam0.mp4", 40, 30, uw, uh)
    video(root / "fall-01-cam1.mp4", 45, 30, uw, uh, seed=1)
    video(root / "fall-02-cam0.mp4", 40, 30, uw, uh)                                 # fall-02-cam1 missing
    video(root / "adl-01-cam0.mp4", 30, 30, uw, uh)
    video(root / "adl-02-cam0.mp4", 30, 30, uw, uh)
    video(root / "adl-01-cam0 (1).mp4", 30, 30, uw, uh)                              # duplicate copy
    corrupt(root / "fall-03-cam0.mp4")
    falls = (_urfd_rows("fall-01", 1, 40, {(5, 34): 0, (35, 40): 1})
             + _urfd_rows("fall-02", 1, 38, {(3, 32): 0, (33, 38): 1})
             + _urfd_rows("fall-03", 1, 40, {(5, 34): 0, (35, 40): 1}))
    (root / "urfall-cam0-falls.csv").write_text("\n".join(falls))                   # LF, no final newline
    adls = (_urfd_rows("adl-01", 3, 30, {(20, 30): 1}, gaps=(10, 11))                # late start, gap, lying
            + ["", "adl-02,x,-1,1,1,1,1,1,1,1,1"]                                     # blank + malformed
            + _urfd_rows("adl-02", 1, 30, {}))
    (root / "urfall-cam0-adls.csv").write_bytes(("\r\n".join(adls) + "\r\n").encode())  # CRLF
    (root / "fall-01-data.csv").write_text("\n".join(f"{f},{(f - 1) * 33},1.0" for f in range(1, 41)))
    (root / "fall-01-data (1).csv").write_text("1,0,1.0\n")                          # duplicate copy
    return root


# ----------------------------------------------------------------------------------------------- CAUCAFall
CAUCA_PREFIX = {"Fall backwards": "cas", "Walk": "cams", "Hop": "sals", "Sit down": "sis", "Fall left": "cis"}


def _cauca_activity(sdir: Path, act: str, stem: str, subject: int, n_avi: int, fall_from: int | None,
                    n_extra: int = 1, name_quirk: str | None = None, bad_txt: int | None = None,
                    fall_until: int | None = None, avi: bool = True):
    d = sdir / act
    d.mkdir(parents=True, exist_ok=True)
    if avi:
        video(d / f"{stem}S{subject}.avi", n_avi, 20)
    (d / "classes.txt").write_text("nofall\nfall\n")
    pre = CAUCA_PREFIX.get(act, "x")
    for k in range(1, n_avi + n_extra + 1):
        num = subject * 100000 + k
        cls = 1 if fall_from is not None and k - 1 >= fall_from and (fall_until is None or k - 1 < fall_until) else 0
        png = f"{pre}{num}"
        txt = f"{pre}{num}"
        if name_quirk == "copia" and k == 3:
            png = f"{pre}{num} - copia"
        if name_quirk == "suffix" and k == 4:
            txt = f"{pre}{num}a"
        (d / f"{png}.png").write_bytes(b"")
        body = f"{cls} 0.512 0.774 0.421 0.198\n"
        if bad_txt is not None and k == bad_txt:
            body = "garbage\n"
        (d / f"{txt}.txt").write_text(body)


def make_caucafall(root: Path) -> Path:
    base = root / "Dataset CAUCAFall" / "CAUCAFall"
    s1, s2, s10 = base / "Subject.1", base / "Subject.2", base / "Subject.10"
    _cauca_activity(s1, "Fall backwards", "FallBackwards", 1, 20, fall_from=12)
    _cauca_activity(s1, "Walk", "Walk", 1, 16, fall_from=None)
    _cauca_activity(s2, "Fall backwards", "FallBackwards", 2, 18, fall_from=9, name_quirk="copia", n_extra=2)
    _cauca_activity(s2, "Hop", "Hop", 2, 15, fall_from=None, name_quirk="suffix")
    _cauca_activity(s10, "Fall left", "FallLeft", 10, 18, fall_from=10, fall_until=14, bad_txt=2)
    _cauca_activity(s10, "Sit down", "SitDown", 10, 15, fall_from=None, avi=False)     # no video
    d = s10 / "Walk"
    d.mkdir(parents=True)
    corrupt(d / "WalkS10.avi")
    (root / "Dataset CAUCAFall" / "Dataset details.xlsx").write_bytes(b"")
    return root


# ----------------------------------------------------------------------------------------------- GMDCSA-24
GMDCSA_HEADER = "File Name,Length (seconds),Time of Recording,Attire,Description, Classes"


def make_gmdcsa24(root: Path) -> Path:
    s1 = root / "Subject 1"
    adl = [GMDCSA_HEADER,
           "01.mp4,01, Day (Light On), Full T-shirt & Trousers, Walking in the room, Walking[0 to 1]",
           "02.mp4,70,Day,Full Shirt & Pant,Yoga, Exercising[0 to 1]; Standing[0 to 1]",           # Length typo
           "03.mp4,01,Day,Full Shirt & Pant,Picking up, Sitting[0.9 to 0.3]; Standing[0 to 0.5; 0.2 to 0.6]",
           "04.mp4,01,Night,Kurta,Reading, Reading; Sitting[0.1 to 0.8]; Standing[0.2 to 0.4; 0.5 to 0.9; "
           "Walking[0.1 to 0.2]"]
    fall = [GMDCSA_HEADER,
            "01.mp4,01, Day (Light On),Full T-shirt & Trousers, Walking to falling, Falling (SW)[0.4 to 1]:; "
            "Walking[0 to 0.4]",
            "02.mp4,01,Day,T-Shirt & Pants,Falling from bed, Falling (BW[0.5 to 1]; Walking[0 to 0.3]",
            "03.mp4,01,Day,T-Shirt,Falling forward, Fall (FW)[0.2 to 1]",                          # missing clip
            "04.mp4,01,Day,T-Shirt,Falling, Falling (BW)[0.3 1]; Eating[0.1 0.2]",                 # corrupt clip
            "05.mp4,01,Day,T-Shirt,Falling from bed, Falling (FW); Sitting[0 to 0.5]",
            "06.mp4,01,Day,T-Shirt,Falling, Falling (BW) [ 0.6 to 1]; Standing [0 to 0.5]"]
    (s1 / "ADL").mkdir(parents=True)
    (s1 / "Fall").mkdir(parents=True)
    (s1 / "ADL.csv").write_text("\n".join(adl))                                     # no final newline
    (s1 / "Fall.csv").write_text("\n".join(fall) + "\n")
    for k in (1, 2, 3, 4):
        video(s1 / "ADL" / f"{k:02d}.mp4", 30, 30)
    video(s1 / "ADL" / "05.mp4", 30, 30)                                          # not in the CSV
    for k in (1, 2, 5, 6):
        video(s1 / "Fall" / f"{k:02d}.mp4", 30, 30)
    corrupt(s1 / "Fall" / "04.mp4")
    video(s1 / "Fall" / "02 (1).mp4", 30, 30)                                       # duplicate copy
    s2 = root / "Subject 2"
    (s2 / "ADL").mkdir(parents=True)
    (s2 / "Fall").mkdir(parents=True)
    (s2 / "ADL.csv").write_text(GMDCSA_HEADER + "\n01.mp4,01,Day,Shirt,Sitting, Sitting[0 to 1]")
    (s2 / "Fall.csv").write_text(GMDCSA_HEADER + "\n01.mp4,01,Day,Shirt,Falling, Falling (FW)[0.5 to 1]")
    video(s2 / "ADL" / "01.mp4", 30, 30)
    video(s2 / "Fall" / "01.mp4", 30, 30)
    return root


def make_all(base: Path) -> dict[str, Path]:
    return {"le2i": make_le2i(base / "le2i"), "urfd": make_urfd(base / "urfd"),
            "caucafall": make_caucafall(base / "caucafall"), "gmdcsa24": make_gmdcsa24(base / "gmdcsa24")}
