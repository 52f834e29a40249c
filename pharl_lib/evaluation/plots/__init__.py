"""Paper-style figures, saved as PDF and PNG under ``paths.figures_dir()``: ``from pharl_lib.evaluation import plots``.

Every function draws on a new figure (or on ``ax`` when given) and returns the figure; with ``name`` it
also saves ``<name>.pdf`` and ``<name>.png`` via :func:`save_figure`. Notebooks put a figure in their
output with :func:`show` (display once, then close). Matplotlib runs headless (Agg); the
style is one small consistent rc set (:data:`STYLE`, applied by :func:`paper_style`). PDFs carry no
creation date, so the same inputs give the same file.

* :func:`plot_severity_kde`: density of projection scores per class along the severity axis (paper Figure 2).
* :func:`plot_category_means`: mean projection score per class, with CIs, per method (paper Figure 3).
* :func:`plot_knn_consistency`: cross-video k-NN diagonal consistency per class, per method (paper Figure 4).
* :func:`plot_paired_deltas`: paired differences with their bootstrap intervals, per compared method.
* :func:`plot_loss_curves`: loss terms and validation loss per epoch from a JSONL training log.
* :func:`plot_confusion`: confusion-matrix heatmap (label fidelity).
* :func:`plot_contact_timeline`: contact intervals per body group over time (docs/design.md §7) with a strip of
  window labels; :func:`plot_frame_strip`, :func:`plot_trajectory`: video frames above it.
* :func:`plot_crop_grid`, :func:`plot_window_scores`: the clips SimFall and real video give the encoder, and a
  run's scores over one real clip (notebook 07).
* :func:`pipeline_figure`: the paper's Figure 1 from one trajectory's stage outputs
  (``pipeline.trajectory_panels``).

Modules: :mod:`.style` (figure infrastructure), :mod:`.results` (metric figures), :mod:`.training`
(training curves), :mod:`.timelines` (contact timelines and frame strips), :mod:`.pipeline_figure`
(Figure 1), :mod:`.transfer` (sim-to-real).
"""
from .results import (plot_category_means, plot_confusion, plot_knn_consistency, plot_paired_deltas,
                      plot_severity_kde)
from .style import (CLASS_COLORS, GROUP_COLORS, GROUP_ORDER, STYLE, SavedFiles, paper_style, plt,
                    save_figure, show)
from .pipeline_figure import pipeline_figure
from .timelines import plot_contact_timeline, plot_frame_strip, plot_trajectory
from .training import loss_keys, plot_loss_curves, read_jsonl
from .transfer import plot_crop_grid, plot_window_scores

__all__ = ["CLASS_COLORS", "GROUP_COLORS", "GROUP_ORDER", "STYLE", "SavedFiles", "loss_keys", "paper_style", "pipeline_figure",
           "plot_category_means", "plot_confusion", "plot_contact_timeline", "plot_crop_grid", "plot_window_scores", "plot_frame_strip",
           "plot_knn_consistency", "plot_loss_curves", "plot_paired_deltas", "plot_severity_kde", "plot_trajectory", "plt",
           "read_jsonl", "save_figure", "show"]
