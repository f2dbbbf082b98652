"""Failure stages and statuses per policy, and the most frequent reasons an episode was not ok."""

from __future__ import annotations

from collections import Counter

from handprior.report import analyses, figures, html, tables
from handprior.report.context import Context, unavailable
from handprior.sources import RunRecords
from handprior.vocabulary import OK, STAGES, STATUSES


def section(c: Context) -> html.Section:
    title = "Failure stages"
    counts = analyses.stage_counts(c.runs)
    statuses = analyses.status_counts(c.runs)
    if not counts and not statuses:
        return unavailable("stages", title, "No RUN_DIR among the sources (datasets carry no stage labels).")
    seen = {stage for counter in counts.values() for stage in counter}
    stages = [s for s in STAGES if s in seen] + sorted(seen - set(STAGES))
    body = ""
    if counts:
        body += html.figure(figures.stage_bars(counts, stages), "failure stages",
                            "Stage: the furthest an episode got (reach → transport → release → lift → done).")
        body += tables.counts_table(counts, stages, "Episodes per furthest stage (full observation, ok episodes)")
    seen_status = {s for counter in statuses.values() for s in counter}
    body += tables.counts_table(statuses, [s for s in STATUSES if s in seen_status] + sorted(
        seen_status - set(STATUSES)), "Episodes per status, every condition (only ok episodes are scored)")
    errors = _frequent_errors(c.runs)
    if errors:
        body += html.table(["policy", "status", "episodes", "error (first of its kind)"],
                           [[p, s, str(n), e] for (p, s, e), n in errors],
                           "The most frequent reasons episodes were not ok", keys=2)
    data = {"stages": {p: dict(k) for p, k in counts.items()}, "statuses": {p: dict(k) for p, k in statuses.items()},
            "errors": [{"policy": p, "status": s, "error": e, "episodes": n} for (p, s, e), n in errors]}
    return html.Section("stages", title, body, data)


def _frequent_errors(runs: list[RunRecords], limit: int = 10) -> list[tuple[tuple[str, str, str], int]]:
    """The ``limit`` most frequent (policy, status, error) of the episodes that are not ok, errors cut to 300
    characters (a reason names its server or episode, so near-identical reasons still differ)."""
    counter = Counter((e.policy, e.status, (e.error or "")[:300])
                      for run in runs for e in run.episodes if e.status != OK)
    return counter.most_common(limit)
