"""Replicated training: per recipe finding, the seeds behind it (study.json ``seeds``; :mod:`handprior.report.recipes`).

For each recipe finding: a strip of per-seed verdicts (each seed's one-checkpoint test alone, level α), a forest
plot of the per-seed effects with the pooled checkpoint-unit effect and the 95 % prediction interval for a new
training run, the between-seed SD, and the **seed-fragile** flag (:mod:`handprior.report.seed_records`).
"""

from __future__ import annotations

from handprior.report import figures, html
from handprior.report.context import Context, unavailable
from handprior.report.finding_index import anchor, effect_text, interval_text, paper_effect
from handprior.report.findings import Finding
from handprior.report.seed_records import RECIPE

TITLE = "Replicated training: the seeds behind each recipe finding"


def section(c: Context) -> html.Section:
    recipes = [f for f in c.findings if f.scope == RECIPE and f.recipe is not None]
    if not recipes:
        return unavailable("seeds", TITLE, "No recipe finding: the study compares no training recipes "
                           "(diversification, wrist, augmentation, composition).")
    replicated = [f for f in recipes if f.recipe.k >= 2]
    body = html.paragraph(
        "A recipe finding is about a training recipe, not one trained checkpoint. With K ≥ 2 independently trained "
        "checkpoints per recipe (study.json seeds) its unit is the checkpoint: each checkpoint's summary over the "
        "episodes all of them share, compared by a t test on checkpoint means (Student's at equal K, Welch's "
        "otherwise). Below, per finding: each seed's own "
        "one-checkpoint test (its verdict alone, level 0.05), the pooled effect, the between-seed SD and the 95 % "
        "prediction interval of the effect a new training run would show. Seed-fragile: one seed supports and "
        "another contradicts, or the pooled interval excludes 0 while the prediction interval holds it.", "note")
    if not replicated:
        body += html.missing("Every recipe here has one checkpoint: each recipe finding describes one checkpoint "
                             "per recipe (its text says how many checkpoints a recipe claim would need).")
    rows = []
    for f in recipes:
        body += _finding(f)
        rows.append({"anchor": anchor(f), "id": f.id, "subject": f.subject, "verdict": f.verdict,
                     **f.recipe.json()})
    return html.Section("seeds", TITLE, body, {"findings": rows})


def _finding(f: Finding) -> str:
    detail = f.recipe
    strip = " ".join(f'<span class="verdict {s.verdict}" title="{html.escape(s.label)}: '
                     f'{html.escape(effect_text(s.estimate, f.unit))} {html.escape(interval_text(s.ci95, f.unit))}">'
                     f"{html.escape(s.verdict)}</span>" for s in detail.seeds)
    table = html.table(["seed", "effect [95 %]", "p", "n", "verdict alone"],
                       [[s.label, f"{effect_text(s.estimate, f.unit)} {interval_text(s.ci95, f.unit)}",
                         "—" if s.p_value != s.p_value else f"{s.p_value:.3g}", str(s.n), s.verdict]
                        for s in detail.seeds], "Per seed: its one-checkpoint test", keys=1)
    head = (f'<h3><a href="#{anchor(f)}"><code>{html.escape(f.id)}</code></a> {html.escape(f.subject)}: '
            f'<span class="verdict {f.verdict}">{html.escape(f.verdict)}</span></h3>')
    fragile = detail.fragile
    words = [f"unit: {detail.unit}", f"K = {detail.k}", html.escape(detail.method)]
    if detail.k >= 2:
        words.append(f"between-seed SD {html.escape(effect_text(detail.between_sd, f.unit).lstrip('+'))}")
        if detail.prediction is not None:
            words.append(f"95 % prediction interval for a new run {html.escape(interval_text(detail.prediction, f.unit))}")
    if fragile:
        words.append(f"<b>seed-fragile</b>: {html.escape(fragile)}")
    text = f"<p>per seed: {strip}</p>{table}<p class=\"note\">{'; '.join(words)}.</p>"
    if detail.k < 2 or detail.pooled is None:
        return head + text
    scale = 100 if f.unit == "rate" else 1
    seeds = [(s.label, scale * s.estimate, tuple(scale * x for x in s.ci95)) for s in detail.seeds]
    estimate, ci = detail.pooled
    paper = paper_effect(f.id)
    png = figures.forest_plot(seeds, (scale * estimate, tuple(scale * x for x in ci)),
                              None if detail.prediction is None else tuple(scale * x for x in detail.prediction),
                              f"{f.id}: {f.subject}", "effect (points)" if scale == 100 else "effect (H)",
                              None if paper is None else scale * paper)
    return head + text + html.figure(png, f"forest plot of {f.id}", "Squares: each seed's effect and 95 % interval "
                                     "(its one-checkpoint test); diamond: the pooled checkpoint-unit effect and its 95 % "
                                     "interval; dashed: the 95 % prediction interval for a new training run.",
                                     max_width=760)
