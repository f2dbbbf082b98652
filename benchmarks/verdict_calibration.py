"""Calibration of the report's verdicts, measured by simulation (prints JSON on stdout).

Studies in five null worlds that look like real policies (:mod:`handprior.report.calibration_worlds`: mirror,
side-asymmetric bimodal H, an H shift without a hand shift, the wrong hand at the floor, checkpoint random
effects) and in the planted world (the paper's effect sizes, checkpoints differing with an SD of 5 points) of the
demo's design — K checkpoints per recipe (the full demo's K, ``FULL.seeds``, by default), the probes on the seed-0
checkpoints, the augmentation compared on seeds 1..K with a sham retrain — go through
:func:`handprior.report.findings.study_findings` — the code ``handprior report`` runs — without figures
(:mod:`handprior.report.calibration`). Printed per world and finding id: the share of studies in which some
instance claims an effect (null: ≤ 5 % for every id the world has no effect for, ≤ 7 % with Monte-Carlo error),
is not testable, and the findings whose 95 % interval disagrees with their p; per id the share of planted
instances ``supported``. The run fails (exit 1) when a null rate exceeds 7 % or an interval disagrees. Also the
check of ``handprior plan``: a paired success difference of 0.30 at the n it recommends, simulated with the
report's own paired test; and the level of the recipe test alone at the augmentation's sizes (K + K checkpoints,
3 × ``--augment`` episodes each), over 200,000 runs: the yardstick for a recipe cell above 5 %.

    nice -n 10 python benchmarks/verdict_calibration.py            # the full demo's sizes, 100 studies per world
    python benchmarks/verdict_calibration.py --write               # also update the report's calibration table
    python benchmarks/verdict_calibration.py --null 20 --planted 10 --designs demo   # a quick look
    python benchmarks/verdict_calibration.py --checkpoints 1 --main 14 --augment 20  # one checkpoint per recipe
    # side by side on a busy machine, then one table (the planted studies in one of the runs only):
    python benchmarks/verdict_calibration.py --designs demo --worlds mirror,asymmetric --null 600 --planted 0 --seed 11 > a.json
    python benchmarks/verdict_calibration.py --designs demo --worlds h_shift,floor --null 600 --planted 0 --seed 12 > b.json
    python benchmarks/verdict_calibration.py --designs demo --worlds checkpoint --null 600 --planted 300 --seed 13 > c.json
    python benchmarks/verdict_calibration.py --merge a.json b.json c.json --write
    python benchmarks/verdict_calibration.py --designs composition --null 300 --planted 100 --seed 3 --write   # merged in

Two designs: ``demo`` (the demo's main study, probes and augmentation: every finding but the composition ones,
the recipe findings with the checkpoint as their unit at K ≥ 2) and ``composition`` (the nine Table II
configurations on the 17 poses, one checkpoint each, ``handprior.report.composition_calibration``: the composition
findings). ``--write`` with one design keeps the other's rates from the existing file.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np

from handprior import fileio
from handprior.demo import FULL
from handprior.metrics.power import DEFAULT_ALPHA, DEFAULT_POWER, paired_sample_size
from handprior.metrics.significance import paired_proportions
from handprior.report.calibration import (
    MONTE_CARLO_LIMIT,
    SimulationSizes,
    calibrate,
    null_claim_rate,
    recipe_test_level,
)
from handprior.report.calibration_worlds import NULL_WORLDS
from handprior.report.composition_calibration import COMPOSITION_IDS, calibrate_composition
from handprior.report.verdict_sections import CALIBRATION_FILE
from handprior.vocabulary import APPLE_LOCATIONS


def plan_check(difference: float, baseline: float, runs: int, seed: int) -> dict:
    """Simulate the design ``handprior plan`` recommends (independent pair members, as the plan assumes) and count
    how often the exact McNemar test rejects."""
    n = paired_sample_size(difference, baseline)
    rng = np.random.default_rng(seed)
    before = rng.random((runs, n)) < baseline
    after = rng.random((runs, n)) < baseline + difference
    detected = sum(paired_proportions(b, a).p_value < DEFAULT_ALPHA for b, a in zip(before, after))
    return {"difference": difference, "baseline": baseline, "recommended_pairs": n, "target_power": DEFAULT_POWER,
            "runs": runs, "detected": detected / runs}


def with_level_check(result: dict, runs: int, seed: int) -> dict:
    """``result`` with the recipe test's level check at its sizes (a demo design of K ≥ 2), unless it has one."""
    sizes = result["sizes"]
    if sizes.get("checkpoints", 1) >= 2 and "recipe_level_check" not in result:
        episodes = len(APPLE_LOCATIONS) * sizes["augment"]  # the augmented pose's shared keys per checkpoint
        result["recipe_level_check"] = recipe_test_level(sizes["checkpoints"], episodes, runs, seed)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--null", type=int, default=100, help="studies per null world")
    parser.add_argument("--planted", type=int, default=100, help="planted studies")
    parser.add_argument("--main", type=int, default=FULL.eval_episodes, help="main episodes per pose × location")
    parser.add_argument("--probe", type=int, default=FULL.probe_episodes, help="confirmation episodes per location")
    parser.add_argument("--augment", type=int, default=FULL.augment_eval_episodes,
                        help="augmentation confirmation episodes per location")
    parser.add_argument("--checkpoints", type=int, default=FULL.seeds,
                        help="training seeds K per A-group recipe (default: the full demo's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plan-runs", type=int, default=2000, help="simulated runs of the plan check")
    parser.add_argument("--level-runs", type=int, default=200_000,
                        help="simulated runs of the recipe test's level check")
    parser.add_argument("--designs", default="demo,composition", help="demo, composition (comma-separated)")
    parser.add_argument("--worlds", default=",".join(NULL_WORLDS), help="null worlds of the demo design (comma-separated)")
    parser.add_argument("--merge", nargs="+", type=Path, default=(), metavar="JSON",
                        help="instead of simulating, merge the outputs of runs over disjoint worlds (e.g. run side by "
                             "side: --worlds mirror,asymmetric --planted 0, ...) into one table")
    parser.add_argument("--write", action="store_true", help=f"write the result to {CALIBRATION_FILE}")
    args = parser.parse_args()
    designs = {d.strip() for d in args.designs.split(",")}
    if not designs or designs - {"demo", "composition"}:
        parser.error(f"--designs {args.designs!r}: choose from demo, composition")
    if args.checkpoints < 1:
        parser.error(f"--checkpoints {args.checkpoints}: give at least 1 checkpoint per recipe")
    started = time.perf_counter()
    sizes = SimulationSizes(args.main, args.probe, args.augment, args.checkpoints)
    if args.merge:
        merged = merge_runs([json.loads(path.read_text()) for path in args.merge])
        finish(with_level_check(merged, args.level_runs, args.seed), args.write)
        return
    if "demo" in designs:
        worlds = tuple(w.strip() for w in args.worlds.split(",") if w.strip())
        if set(worlds) - set(NULL_WORLDS):
            parser.error(f"--worlds {args.worlds!r}: choose from {', '.join(NULL_WORLDS)}")
        result = calibrate(sizes, args.null, args.planted, args.seed, worlds=worlds)
        result["plan_check"] = plan_check(0.30, 0.35, args.plan_runs, args.seed)
        with_level_check(result, args.level_runs, args.seed)
    else:
        result = json.loads(CALIBRATION_FILE.read_text())  # the demo design's measured rates, kept
    if "composition" in designs:
        merge_composition(result, calibrate_composition(sizes, args.null, args.planted, args.seed))
    measured = {"created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "seconds": round(time.perf_counter() - started, 1)}
    # When and how long: for the demo design at the top level, for the composition design in its own entry.
    result.update(measured if "demo" in designs else {})
    if "composition" in designs:
        result["composition"].update(measured if designs == {"composition"} else {})
    finish(result, args.write)


def finish(result: dict, write: bool) -> None:
    """Print the result, and its failures on stderr; write it with ``write``; exit 1 on a failure."""
    text = json.dumps(result, indent=1)
    print(text)
    failures = calibration_failures(result)
    for failure in failures:
        print(failure, file=sys.stderr)
    if write:
        fileio.write_text(CALIBRATION_FILE, text + "\n")  # the shipped table: never left half-written
        print(f"wrote {CALIBRATION_FILE}", file=sys.stderr)
    if failures:
        sys.exit(1)


def merge_runs(results: list[dict]) -> dict:
    """One result from runs over disjoint worlds (the demo design's, at the same sizes; a composition run's worlds,
    planted rates and sizes are merged as :func:`merge_composition` does). The planted rates come from the run
    that simulated some planted studies (one run only)."""
    composition = [r for r in results if set(r["planted"]) <= set(COMPOSITION_IDS)]
    demo = [r for r in results if r not in composition]
    if len({json.dumps(r["sizes"], sort_keys=True) for r in demo}) > 1:
        sys.exit("--merge: the demo-design runs have different sizes: " + "; ".join(json.dumps(r["sizes"]) for r in demo))
    planted = [r for r in demo if r["planted_studies"]]
    if len(planted) > 1:
        sys.exit("--merge: more than one run simulated planted studies (give --planted 0 to all but one)")
    checkpoints = demo[0]["sizes"].get("checkpoints", 1)
    out = {**demo[0], "worlds": {}, "planted": {}, "by_subject": {}, "planted_studies": 0,
           "null_studies": max(r["null_studies"] for r in demo), "seconds": round(sum(r.get("seconds", 0) for r in demo), 1)}
    for r in demo:
        out["worlds"].update({w: e for w, e in r["worlds"].items() if w != "planted" or r["planted_studies"]})
    for r in planted:
        out["planted"], out["by_subject"], out["planted_studies"] = r["planted"], r["by_subject"], r["planted_studies"]
    for world, entry in out["worlds"].items():  # which ids have an effect in a world: the worlds' definitions
        entry["effects"] = list(NULL_WORLDS[world].effects_at(checkpoints)) if world in NULL_WORLDS else entry["effects"]
        for key in ("claim", "not_testable", "absent"):  # the demo design never produces a composition finding
            entry[key] = {i: (None if i in COMPOSITION_IDS else v) for i, v in entry.get(key, {}).items()}
    for r in composition:
        merge_composition(out, dict(r))
    return out


def merge_composition(result: dict, composition: dict) -> None:
    """The composition design's worlds, planted rates and sizes into the demo design's ``result``."""
    for world, entry in composition.pop("worlds").items():
        mine = result["worlds"].setdefault(world, {**entry, "claim": {}, "not_testable": {}, "absent": {},
                                                   "disagreements": {}})
        for key in ("claim", "not_testable", "absent", "disagreements"):
            mine.setdefault(key, {}).update(entry[key])
        mine["effects"] = sorted(set(mine["effects"]) | set(entry["effects"]))
    result["planted"].update(composition.pop("planted"))
    result.setdefault("by_subject", {}).update(composition.pop("by_subject"))
    result["composition"] = {**composition, "design": "the nine Table II configurations on 17 poses × 3 "
                             "locations × main episodes (handprior.report.composition_calibration)"}


def calibration_failures(result: dict) -> list[str]:
    """Null claim rates above the Monte-Carlo limit, and intervals that disagree with their p."""
    out = []
    for world, entry in result["worlds"].items():
        for finding_id in entry["claim"]:
            null = null_claim_rate(result, world, finding_id)
            if world != "planted" and null is not None and null > MONTE_CARLO_LIMIT:
                out.append(f"{world}: {finding_id} claims in {null:.1%} of null studies")
        out += [f"{world}: {n} {finding_id} finding(s) whose interval disagrees with p"
                for finding_id, n in entry["disagreements"].items() if n]
    return out


if __name__ == "__main__":
    main()
