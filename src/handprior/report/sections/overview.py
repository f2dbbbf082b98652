"""The overview: sources, window, σ pool, interval methods, policies, poses, conditions, study notes."""

from __future__ import annotations

from handprior.report import html, tables
from handprior.report.context import Context


def section(c: Context) -> html.Section:
    r = c.result
    rule = r.params.sigma_pool
    pool = int(rule.mask(r.labels).sum())
    left_out = f", without {', '.join(sorted(rule.outside))}" if rule.outside else ""
    episodes = f", episodes {rule.episodes[0]}–{rule.episodes[1] - 1}" if rule.episodes else ""
    conditions = sorted({cond for _, _, cond in c.cells.stats})
    facts = [
        ("sources", ", ".join(str(run.path) for run in c.runs)),
        ("HandPriorScore", f"{c.window}, ε = {r.params.eps:g}"),
        ("σ pool", f"{pool} ok full-observation, no-intervention episodes of the learned policies{left_out}"
                   f"{episodes} (docs/metrics.md, “The σ pool”)"),
        ("intervals", f"rates: Wilson 95 %; μ, H_prior, H_target: bootstrap ({r.params.n_boot} replicates over "
                      f"episodes within cell × apple location, seed {r.params.seed}); paired tests: exact McNemar"),
        ("policies", ", ".join(sorted({policy for policy, _, _ in c.cells.stats}))),
        ("poses", ", ".join(c.cells.poses())),
        ("conditions", ", ".join(conditions)),
        ("episodes", f"{len(r.labels)} ({int((~r.labels.ok).sum())} excluded: status not ok)"),
    ]
    if c.study.quick:
        facts.append(("mode", "quick: small sizes, policies may be weak, the verdicts rest on few episodes"))
    body = tables.key_value_table(facts)
    if c.study.notes:
        body += html.heading("Notes") + html.bullet_list([html.escape(n) for n in c.study.notes])
    data = {"window": r.params.window, "window_s": r.params.window / c.control_hz if c.control_hz else None,
            "t0": r.params.t0, "lam": r.params.lam, "control_hz": c.control_hz, "sigma_pool_episodes": pool,
            "quick": c.study.quick, "notes": list(c.study.notes), "conditions": conditions}
    return html.Section("overview", "Overview", body, data)
