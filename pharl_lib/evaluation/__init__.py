"""Post-hoc evaluation (paper §4.2, §4.6): metrics, the evaluation protocol, results tables, figures.

``metrics``   the metric definitions (severity axis, Spearman/Kendall, POA, AP/AUC, PCR, k-NN consistency)
``probes``    the linear probes of the contact and fall metrics (grouped-CV choice of C, the train subsample)
``resample``  the bootstrap's fast path (ResampleMetrics, percentile_ci)
``protocol``  evaluate, metrics_row, knn_by_split, probe_sensitivity
``compare``   paired trajectory-bootstrap differences of two methods
"""
from .metrics import (CLASS_NAMES, METRIC_LABELS, METRICS, MetricError, category_means, kendall_tau_b,
                      knn_consistency, pcr, poa_macro, poa_macro_sampled, poa_pairwise, severity_axis, severity_scores,
                      spearman_rho)
from .protocol import evaluate, knn_by_split, metrics_row

__all__ = ["CLASS_NAMES", "METRIC_LABELS", "METRICS", "MetricError", "category_means", "evaluate",
           "kendall_tau_b", "knn_by_split", "knn_consistency", "metrics_row", "pcr", "poa_macro", "poa_macro_sampled",
           "poa_pairwise", "severity_axis", "severity_scores", "spearman_rho"]
