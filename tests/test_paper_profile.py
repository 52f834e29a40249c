"""The `paper` profile takes the paper's value wherever the paper states a setting (docs/deviations.md): each row
below is a config field, the value the paper gives, and the paper's own words for it (the .tex text)."""
import pytest

from pharl_lib.config import load_config

STATED = [
    ("simfall.counts", {"caucafall": [50, 50], "gmdcsa24": [79, 81], "le2i": [130, 60], "urfd": [60, 40]},
     r"CAUCAFall & 100 & 50 & 50 ... Total & 550 & 319 & 231 (Table 1)"),
    ("data.split_fractions", [438 / 550, 56 / 550, 56 / 550], r"The final split is 438/56/56 trajectories (train/val/test)"),
    ("physics.impulse_threshold", 0.0, r"Window labels are computed with a minimum impulse threshold of 0.0~N$\cdot$s"),
    ("physics.boundary_velocity", "zero",
     r"Zero-velocity initialization improves numerical stability but may attenuate certain dynamic effects"),
    ("physics.posture_hold", 0.0, r"estimated human motion is retargeted to a high-fidelity humanoid model, and "
                                  r"short-horizon simulation produces coarse contact outcomes (no weld described)"),
    ("physics.head_clearance_m", 0.0, r"\textit{Head}, & if head-contact impulse is present in $\mathcal{S}_{\mathcal{W}}$ (Eq. 2)"),
    ("clips.crop", "full", r"PHARL takes raw RGB clips as model input"),
    ("train.width_mult", 1.0, r"We use a ResNet-18 encoder with temporal average pooling and a projection head"),
    ("train.epochs", 100, r"All models are trained for 100 epochs"),
    ("train.lr", 1e-4, r"Baseline and PHARL runs share learning rate $1\times10^{-4}$"),
    ("train.lr_schedule", "constant", r"share learning rate $1\times10^{-4}$ (no schedule stated)"),
    ("train.tau", 0.2, r"trajectory-contrast temperature $\tau=0.2$"),
    ("train.tau_p", 0.2, r"PHARL further uses an auxiliary physics temperature of 0.2"),
    ("train.phys_anchors", "contact",
     r"P_i^{phys}=\{j \mid y_j^{\text{phys}}=y_i^{\text{phys}},\; y_i^{\text{phys}}\in\{\textit{Head, Trunk}\}, ...\} (Eq. 6)"),
    ("train.phys_form", "sum", r"-\log \frac{\sum_{j\in P_i^{phys}}\exp(...)}{\sum_{k \in Q_i}\exp(...)} (Eq. 7)"),
    ("train.traj_pos_dt_s", 0.0, r"positives are other views/windows from the same trajectory"),
    ("train.label_mode", "union", r"when both are used, sources are merged by per-category maximum impulse"),
    ("train.checkpoint", "min_val_loss", r"Model checkpoints are selected solely based on the minimum validation loss"),
    ("evaluation.checkpoints", ["best", "final"],
     r"We select the primary checkpoint by minimum validation loss and additionally report final-epoch checkpoints"),
    ("evaluation.knn_k", 10, r"same-video neighbors are excluded before selecting up to top-$k$ valid neighbors ($k=10$)"),
]


def _get(cfg, dotted):
    section, field = dotted.split(".")
    return getattr(getattr(cfg, section), field)


@pytest.mark.parametrize("field,value,tex", STATED, ids=[s[0] for s in STATED])
def test_the_paper_profile_says_what_the_paper_says(monkeypatch, field, value, tex):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    numeric = isinstance(value, float) or (isinstance(value, list) and all(isinstance(v, float) for v in value))
    assert _get(load_config("paper"), field) == (pytest.approx(value) if numeric else value), tex


def test_the_warm_up_the_paper_names_is_on_and_the_other_profiles_are_unchanged(monkeypatch):
    """"PHARL further uses ... warmup-based physics-weight scheduling": on in `paper`. The `cpu` profile keeps
    its documented deviations (docs/deviations.md)."""
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    paper, cpu = load_config("paper"), load_config("cpu")
    assert paper.train.warmup_epochs > 0
    assert (cpu.physics.boundary_velocity, cpu.clips.crop, cpu.train.lr, cpu.train.tau_p, cpu.train.checkpoint,
            cpu.train.phys_anchors, cpu.train.lambda_phys) == ("finite-difference", "person", 1e-3, 0.1, "last_epoch",
                                                              "all", 25.0)
