"""Pure metrics over arrays (numpy only, no I/O): HandPriorScore and its target-controlled components,
behaviour rates with Wilson intervals, bootstrap intervals, paired tests and representation distances.

Modules:
    handprior_score  Δa, σ, M, A_S, H_raw, H, μ_x, H_prior, H_target (paper §III), over ragged step batches
    rates            success, hand-attempt, wrong-hand and bimanual-indecision rates with Wilson intervals
    bootstrap        stratified episode-resampling replicates and percentile intervals
    paired           matched-episode pairing, exact McNemar test, paired difference of H
    representation   cosine distances between full and wrist-masked representations over time
    cells            per-(policy, pose, condition) cells, pose-group summaries, the handprior.metrics/1 document
"""

from handprior.metrics.cells import EpisodeLabels, MetricParams, MetricsResult, compute_metrics, metrics_document
from handprior.metrics.handprior_score import DecisionWindow, RaggedSteps

__all__ = [
    "DecisionWindow",
    "EpisodeLabels",
    "MetricParams",
    "MetricsResult",
    "RaggedSteps",
    "compute_metrics",
    "metrics_document",
]
