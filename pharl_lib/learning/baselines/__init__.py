"""Paper §4.3 baselines: the objectives of the trainer's baseline methods (rows of ``learning.methods.METHODS``).

Every baseline trains PHARL's encoder on the same data, splits, augmented views, trajectory positives
(the plain trajectory sampler, no physics labels) and, where it has negatives, the same memory bank;
only the objective (and, for some, a small trained head in ``extra``) differs. One module each, whose
docstring states what the paper fixes, what this project chose and why:

- ``vanilla``: Eq. (1) multi-positive InfoNCE, sum inside the log; bank (the PHARL objective with
  every PHARL switch off);
- ``vanilla-out``: the same in SupCon's mean-of-logs form (L_out), an ablation of the form;
- ``hnm``: MoCHi hard-negative mixing on Eq. (1), same-trajectory entries masked before the top-N, on a
  momentum (EMA) key encoder whose keys fill the bank; checkpoint chosen among mixing epochs (``hnm.py``);
- ``bt``: Barlow Twins on its own BN projector (``heads.py``), D / B / lambda from ``train.bt_*`` (defaults
  D = embed_dim, B = batch_size, lambda = 1/D; ``bt.py``); no bank;
- ``simsiam``: SimSiam's BN projector (``heads.py``) and BN-bottleneck predictor + stop-gradient with a
  third, temporal-phase-bucket view (``simsiam.py``, ``learning/phase.py``); no bank;
- ``cd``: instance-level InfoNCE + feature-level NT-Xent - normalised entropy (``cd.py``); bank;
  feature heads;
- ``mgc``: window-level InfoNCE + local-to-trajectory-global alignment (``mgc.py``); bank; predictor.

``heads.py`` holds the two methods' own projection heads (``MethodSpec.head``); the embedding every table
scores is still the encoder's z = normalise(head(h)). How each baseline departs from its own paper is in
docs/deviations_baselines.md.

Options a baseline cannot honour (e.g. ``MethodSpec("x", objective=SimSiam(), bank=True)``) raise a
``ValueError`` listing what the objective accepts (``common.Baseline.validate``); an unknown method
name raises a ``KeyError`` listing the known ones (``methods.get_method``).
"""
from __future__ import annotations

from .bt import BarlowTwins
from .cd import ContrastiveDisentangling
from .common import Baseline, trajectory_partner
from .hnm import HNM
from .mgc import MultiGrainedContrast
from .simsiam import SimSiam

BASELINES = ("vanilla", "hnm", "bt", "simsiam", "cd", "mgc")

__all__ = ["BASELINES", "Baseline", "BarlowTwins", "ContrastiveDisentangling", "HNM", "MultiGrainedContrast",
           "SimSiam", "trajectory_partner"]
