"""A smoke world dressed as a real benchmark, for the sim-to-real tests (test_sim_to_real, test_shipped_checkpoint)."""


def as_real(cfg):
    """The smoke world's own labelled windows and clips dressed as a real benchmark (subjects from the clips)."""
    from pharl_lib import pipeline

    index = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, index, progress=False)
    arr = pipeline.clips(cfg, index, lab)
    subj = {t: f"s{i % 3}" for i, t in enumerate(sorted(lab.traj_id.unique()))}
    return cfg, lab.assign(subject=lab.traj_id.map(subj)), arr
