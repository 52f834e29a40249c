"""The studies: the code that chooses a setting by measurement, or writes a file of ``figures/`` that no
notebook writes.

Each study is a module run as ``python -m pharl_lib.studies.NAME`` (``make studies`` lists them,
``make studies STUDY=NAME ARGS="..."`` runs one); docs/studies.md gives what each measures and writes.
``make paper`` runs none of them: their tables are committed, and the notebooks read them. A study imports
public names only and no other study; what two studies share is in a module that is no study:
:mod:`.selection` (the training studies' selection world, labelling and override merge) and
:mod:`.labelling` (the label study's settings and scores).
"""

# every study, in the order docs/studies.md describes them: SimFall, labelling, pose, training, inference
STUDIES = ("simfall_outcomes", "physics_levers", "label_fidelity", "label_study", "label_errors",
           "pose_simfall", "calibrate_noise", "pose_real_clips", "levers", "learning", "tuning", "embed_real_fall",
           "transfer")
SHARED = ("selection", "labelling")      # modules the studies share; none of them is run
