"""Report sections: the paper's Table I (training datasets) and Table II (training configurations).

Both are read from what the runs already name, never typed in: every ``builtin:DIR`` policy in a run's manifest
points at its checkpoint, whose ``mixture.json`` lists the datasets it was trained on (path, camera format,
target task, frames, natural share and effective weight) and whether the sim ratio was natural or reweighted
(Table II); each of those datasets' own ``meta/`` files give its episodes, frames, cameras, start poses and
tasks (Table I). A policy that is not a built-in checkpoint (a GR00T server, the scripted expert) has no mixture
file and is listed as such.
"""

from __future__ import annotations

from pathlib import Path

from handprior.report import html
from handprior.sources import DatasetFacts, dataset_facts, policy_mixtures

TABLE1_TITLE = "Training datasets and observation configurations (Table I)"
TABLE2_TITLE = "Training configurations (Table II)"


def _datasets_table(facts: list[DatasetFacts]) -> str:
    rows = [[Path(f.path).name, f.path, "—" if f.episodes is None else str(f.episodes),
             "—" if f.frames is None else f"{f.frames:,}", ", ".join(f.cameras) or "none",
             f"{len(f.poses)}: " + ", ".join(f.poses[:10]) + (" …" if len(f.poses) > 10 else ""),
             "; ".join(f.tasks) or "—", f.note] for f in facts]
    return html.table(["dataset", "path", "episodes", "frames", "cameras", "start poses", "tasks", "note"], rows,
                      "From each dataset's meta/info.json and meta/episodes.jsonl", keys=1)


def table1_section(c) -> html.Section:
    mixtures = {name: m for name, m in policy_mixtures(c.runs).items() if m}
    paths = list(dict.fromkeys(d["path"] for m in mixtures.values() for d in m.get("datasets", [])))
    if not paths:
        reason = "No built-in checkpoint with a mixture.json among the runs' policies."
        return html.Section("datasets", TABLE1_TITLE, html.missing(reason), {"note": reason}, available=False)
    facts = [dataset_facts(p) for p in paths]
    body = html.paragraph(
        "The paper's Table I lists P_sim (sim teleop PickApple: 304 diversified episodes with high and wrist cameras; "
        "306 pre-diversification episodes), P_real (real PickApple, high camera) and the real Unitree task groups "
        "(7-task, 13-common, 13-all). Here: every dataset a policy of these runs was trained on.")
    data = {"datasets": [{"path": f.path, "episodes": f.episodes, "frames": f.frames, "fps": f.fps,
                          "cameras": list(f.cameras), "poses": list(f.poses), "tasks": list(f.tasks), "note": f.note}
                         for f in facts]}
    return html.Section("datasets", TABLE1_TITLE, body + _datasets_table(facts), data)


def table2_section(c) -> html.Section:
    mixtures = policy_mixtures(c.runs)
    if not any(mixtures.values()):
        reason = "No built-in checkpoint with a mixture.json among the runs' policies."
        return html.Section("training", TABLE2_TITLE, html.missing(reason), {"note": reason}, available=False)
    rows, data = [], []
    for name, m in sorted(mixtures.items()):
        if m is None:
            rows.append([name, "—", "—", "—", "—", "not a built-in checkpoint: no mixture file"])
            data.append({"policy": name, "mixture": None})
            continue
        datasets = m.get("datasets", [])
        share = m.get("target_share")
        rows.append([
            name,
            "; ".join(f"{Path(d['path']).name} ({d.get('frames', 0):,} frames, weight {d.get('weight', 0):.3f})"
                      for d in datasets),
            ", ".join(dict.fromkeys(str(d.get("camera_format")) for d in datasets)),
            ", ".join(m.get("cameras", [])) or "—",
            f"{m.get('mode', '?')}" + ("" if m.get("sim_ratio") is None else f" (α = {m['sim_ratio']:g})"),
            "—" if share is None else f"{share:.1%}",
        ])
        data.append({"policy": name, "mixture": m})
    body = html.paragraph(
        "The paper's Table II: A1/A2 (P_sim only, high camera / high + wrist), B1–B3 (P_sim plus growing real data, "
        "high camera, natural sim ratio), C1–C3 (the same with wrist streams, zero-filled where missing), D/E "
        "(P_sim + 7-task reweighted to a 45.5 % sim ratio, high / high + wrist). Here: each checkpoint's mixture.json.")
    body += html.table(["policy", "datasets", "camera formats", "cameras rendered", "sim ratio", "target share"],
                       rows, "From each checkpoint's mixture.json", keys=1)
    return html.Section("training", TABLE2_TITLE, body, {"policies": data})
