"""Table IV: the same intervention across the policies that ran it."""

from __future__ import annotations

from handprior.report import analyses, html, tables
from handprior.report.context import Context, test_json, unavailable


def section(c: Context) -> html.Section:
    title = "Cross-policy transfer of interventions (Table IV)"
    rows = analyses.transfer_rows(c.interventions)
    if not rows:
        return unavailable("transfer", title, "No pose intervention in the runs.")
    n_policies = {cond: len({r.after.policy for r in rows if r.after.condition == cond}) for cond in
                  {r.after.condition for r in rows}}
    body = html.paragraph("The same intervention for every policy that ran it: the base pose's rate (original) and "
                          "the rate after the swap, with the paired test.")
    single = sorted(cond for cond, n in n_policies.items() if n == 1)
    if single:
        body += html.paragraph("Run by one policy only (no transfer to test): " + ", ".join(single) + ".", "note")
    data = {"rows": [{"intervention": r.after.condition, "policy": r.after.policy, "base": r.after.base,
                      "source": r.after.source, "measure": r.after.measure, "original": r.original.rate.as_json(),
                      "after": r.after.rate.as_json(), "test": test_json(r.after.test)} for r in rows]}
    return html.Section("transfer", title, body + tables.transfer_table(rows), data)
