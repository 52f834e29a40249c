"""Paper §4.3 baselines: the objectives of the trainer's baseline methods (rows of ``learning.methods.METHODS``).

Every baseline trains PHARL's encoder on the same data, splits, augmented views, trajectory positives
(the plain trajectory sampler, no physics labels) and, where it has negatives, the same memory bank;
only the objective (and, for some, a small trained head in ``extra``) differs. One module each, whose
docstring states what the paper fixes, what this project chose and why:

- ``vanilla``: Eq. (1) multi-positive InfoNCE, sum inside the log; bank (the PHARL objective with
  every PHARL switch off);
- ``vanilla-out``: the same in SupCon's mean-of-logs form (L_out), an ablation of the form;
- ``hnm``: MoCHi hard-negative mixing on Eq. (1), same-trajectory entries masked before the top-N
  (``hnm.py``); bank;
- ``bt``: Barlow Twins on the pre-normalisation projection, lambda = 1/D (``bt.py``); no bank;
- ``simsiam``: predictor + stop-gradient with a third, temporal-phase-bucket view (``simsiam.py``,
  ``learning/phase.py``); no bank; predictor head;
- ``cd``: instance-level InfoNCE + feature-level NT-Xent - normalised entropy (``cd.py``); bank;
  feature heads;
- ``mgc``: window-level InfoNCE + local-to-trajectory-global alignment (``mgc.py``); bank; predictor.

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
