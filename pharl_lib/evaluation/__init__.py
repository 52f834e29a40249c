"""Post-hoc evaluation (paper §4.2, §4.6): metrics, results tables, figures."""
from .metrics import (CLASS_NAMES, METRIC_LABELS, METRICS, MetricError, category_means, evaluate,
                      kendall_tau_b, knn_by_split, knn_consistency, metrics_row, pcr, poa_macro, poa_macro_sampled,
                      poa_pairwise, severity_axis, severity_scores, spearman_rho)

__all__ = ["CLASS_NAMES", "METRIC_LABELS", "METRICS", "MetricError", "category_means", "evaluate",
           "kendall_tau_b", "knn_by_split", "knn_consistency", "metrics_row", "pcr", "poa_macro", "poa_macro_sampled",
           "poa_pairwise", "severity_axis", "severity_scores", "spearman_rho"]
