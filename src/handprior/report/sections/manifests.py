"""Manifests and provenance of every RUN_DIR."""

from __future__ import annotations

import json

from handprior import __version__
from handprior.numerics import checkpoint_numerics, current_numerics, describe_numerics
from handprior.report import html, tables
from handprior.report.context import Context


def section(c: Context) -> html.Section:
    title = "Manifests and provenance"
    body = html.paragraph("Everything needed to reproduce these runs: the policies and their provenance, the "
                          "pose-set hash, the rollout settings, the package version and git commit, and the numerics "
                          "(precision, CPU, BLAS) of each run and of each built-in policy's training.", "note")
    trainings: dict[str, dict | None] = {}  # built-in policy → its checkpoint's numerics
    for run in c.runs:
        body += html.heading(str(run.path))
        if not run.is_run:
            body += html.missing("A LeRobot dataset: no manifest.")
            continue
        m = run.manifest
        facts = [(key, _text(m.get(key))) for key in ("schema", "created", "package_version", "git_commit", "seed",
                                                      "pose_set_hash", "episodes", "locations", "masks")]
        facts.append(("settings", _text(m.get("settings"))))
        facts.append(("numerics", "; resumed with ".join(map(describe_numerics, [m.get("numerics"),
                                                                                 *m.get("numerics_resumed", [])]))))
        facts.append(("poses", ", ".join(m.get("poses", {}))))
        facts.append(("interventions", "; ".join(f"{name} (base {iv.get('base')})"
                                                 for name, iv in m.get("interventions", {}).items()) or "none"))
        body += tables.key_value_table(facts)
        trainings.update({name: checkpoint_numerics(info["checkpoint"]) for name, info in m.get("policies", {}).items()
                          if info.get("checkpoint")})
        body += html.table(["policy", "spec", "provenance", "trained with"],
                           [[name, info.get("spec", ""), _text({k: v for k, v in info.items() if k != "spec"}),
                             describe_numerics(trainings.get(name)) if info.get("checkpoint") else "—"]
                            for name, info in m.get("policies", {}).items()], "Policies", keys=3)
        body += html.details("manifest.json", html.preformatted(json.dumps(m, indent=1)))
    seeds = {json.dumps(run.manifest.get("seed")) for run in c.runs if run.is_run}
    if len(seeds) > 1:
        body += html.missing("The runs used different seeds: pairs across them match episode indices, not seeds.")
    data = {"runs": [{"path": str(run.path), "manifest": run.manifest} for run in c.runs], "report_version": __version__,
            "numerics": current_numerics().to_json(), "trainings": trainings}
    return html.Section("manifests", title, body, data)


def _text(value) -> str:
    return "—" if value is None else value if isinstance(value, str) else json.dumps(value)
