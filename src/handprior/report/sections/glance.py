"""Findings at a glance: one table at the top of the page, a row per finding grouped by the paper's question,
filterable by verdict and policy (inline script, no server); a click on a row opens the finding's text below it.
"""

from __future__ import annotations

import itertools

from handprior.report import html
from handprior.report.context import Context
from handprior.report.finding_index import (
    OTHER,
    QUESTIONS,
    anchor,
    effect_text,
    finding_unit,
    interval_text,
    paper_effect,
    policies_named,
    question,
)
from handprior.report.findings import Finding
from handprior.report.verdicts import FINDINGS, VERDICTS

TITLE = "Findings at a glance"
HEADER = ("finding", "policy or configuration", "unit", "verdict", "effect [95 %]", "the paper", "n", "MDE")


def section(c: Context) -> html.Section:
    findings = c.findings
    policies = c.cells.policies()
    body = html.paragraph("One row per finding, grouped by the paper's question; click a row for its text (test, "
                          "p, adjusted p, what n would decide it). Effects of rates are in points; MDE: the smallest "
                          "effect the test detects with 80 % power at its n.", "note")
    headline = _headline(c.built.get("diagnosis"), c.study.recipe_of)
    body = (f'<p class="headline">{headline}</p>' if headline else "") + body
    body += _filters(findings, policies)
    body += _table(findings, policies)
    rows = [{"anchor": anchor(f), "id": f.id, "question": question(f.id)[0], "subject": f.subject,
             "policies": policies_named(f, policies), "unit_of_inference": f.scope, "test_unit": f.test_unit,
             "checkpoints": f.recipe.k if f.recipe is not None else 1, "verdict": f.verdict,
             "effect": f.effect, "ci95": None if f.ci95 is None else list(f.ci95), "paper_effect": paper_effect(f.id),
             "n": f.n, "mde": f.mde, "unit": f.unit} for f in findings]
    return html.Section("glance", TITLE, body, {"rows": rows})


HEADLINE_ITEMS = 8
"""At most this many statements in the diagnosis line (the Diagnosis section has them all)."""


def _headline(diagnosis: html.Section | None, recipe_of=lambda policy: policy) -> str:
    """One line from the diagnosis: where each recipe fails and why, its hand priors (or that nothing is). A
    recipe's checkpoints are one statement per pose and cause ("3 of 5 checkpoints"), so K training seeds do not
    multiply the line (:func:`_statements_text` orders and bounds them)."""
    if diagnosis is None or not diagnosis.available:
        return ""
    members: dict[str, set] = {}
    statements: dict[tuple, list] = {}
    for d in diagnosis.data["policies"]:
        recipe = recipe_of(d["policy"])
        members.setdefault(recipe, set()).add(d["policy"])
        for w in d["weak_poses"]:
            statements.setdefault((recipe, "weak", w["pose"], w["cause"]), []).append(w["success"]["rate"])
        for b in d["biases"]:
            statements.setdefault((recipe, "bias", b["pose"], b["cause"]), []).append(None)
    text = _statements_text(statements, members) if statements else \
        "Nothing is supported: no pose-dependent failure, no hand bias."
    return f'<b>Diagnosis</b>: {html.escape(text)} <a href="#diagnosis">Why, and what to do next</a>.'


def _statements_text(statements: dict[tuple, list], members: dict[str, set]) -> str:
    """The diagnosis line's statements: each recipe's most shared first, the recipes in turn, at most
    :data:`HEADLINE_ITEMS`."""
    by_recipe: dict[str, list] = {}
    for item in sorted(statements.items(), key=lambda item: -len(item[1]) / len(members[item[0][0]])):
        by_recipe.setdefault(item[0][0], []).append(item)
    # Round robin over the recipes, so every recipe with a statement is named before any gets its second.
    ranked = [item for rank in itertools.zip_longest(*by_recipe.values()) for item in rank if item is not None]
    parts = []
    for (recipe, kind, pose, cause), rates in ranked[:HEADLINE_ITEMS]:
        k, of = len(rates), len(members[recipe])
        who = recipe if of == 1 else f"{recipe} ({k} of {of} checkpoints)"
        if kind == "bias":
            parts.append(f"{who}: {cause} at {pose}")
            continue
        rate = (f"{100 * min(rates):.0f}–{100 * max(rates):.0f} %" if len(set(rates)) > 1
                else f"{100 * rates[0]:.0f} %")
        parts.append(f"{who} fails at {pose} ({rate}; {cause})")
    more = len(ranked) - HEADLINE_ITEMS
    return "; ".join(parts) + (f"; and {more} more statements." if more > 0 else ".")


def _filters(findings: list[Finding], policies: list[str]) -> str:
    seen = [v for v in VERDICTS if any(f.verdict == v for f in findings)]
    verdicts = "".join(f'<option value="{v}">{v}</option>' for v in seen)
    names = "".join(f'<option value="{html.escape(p)}">{html.escape(p)}</option>' for p in policies)
    return (f'<div class="filters">verdict <select id="glance-verdict"><option value="">every verdict</option>'
            f'{verdicts}</select> policy <select id="glance-policy"><option value="">every policy</option>{names}'
            f'</select> <span id="glance-count">{len(findings)} findings</span></div>')


def _table(findings: list[Finding], policies: list[str]) -> str:
    head = "".join(f'<th class="key">{h}</th>' if i < 2 else f"<th>{h}</th>" for i, h in enumerate(HEADER))
    groups = []
    for key, label in [(k, lab) for k, lab, _ in QUESTIONS] + [OTHER]:
        members = [f for f in findings if question(f.id)[0] == key]
        if not members:
            continue
        rows = "".join(_row(f, policies) for f in members)
        groups.append(f'<tbody data-question="{key}"><tr class="question"><th class="key" colspan="{len(HEADER)}">'
                      f"{html.escape(label)}</th></tr>{rows}</tbody>")
    return (f'<div class="scroll"><table id="glance-table" class="glance"><thead><tr>{head}</tr></thead>'
            f"{''.join(groups)}</table></div>")


def _paper(f: Finding) -> str:
    """The paper's effect; unsigned (±) for a claim either sign supports."""
    text = effect_text(paper_effect(f.id), f.unit)
    spec = FINDINGS.get(f.id)
    return "±" + text[1:] if spec is not None and spec.direction == 0 and text != "—" else text


def _row(f: Finding, policies: list[str]) -> str:
    named = policies_named(f, policies)
    effect = f"{effect_text(f.effect, f.unit)} {interval_text(f.ci95, f.unit)}".strip()
    cells = [f"<code>{html.escape(f.id)}</code>", html.escape(f.subject or "—"), finding_unit(f),
             f'<span class="verdict {f.verdict}">{f.verdict}</span>', html.escape(effect),
             html.escape(_paper(f)), "—" if f.n is None else str(f.n),
             html.escape(effect_text(f.mde, f.unit).lstrip("+"))]
    tds = "".join(f'<td class="key">{x}</td>' if i < 2 else f"<td>{x}</td>" for i, x in enumerate(cells))
    data = f'data-verdict="{f.verdict}" data-policies="{html.escape("|" + "|".join(named) + "|")}"'
    return (f'<tr class="finding" id="{anchor(f)}" {data} tabindex="0" title="click: the finding\'s text">{tds}</tr>'
            f'<tr class="prose" data-for="{anchor(f)}" hidden><td class="key" colspan="{len(HEADER)}">'
            f"{html.escape(f.text)}</td></tr>")
