"""Calibration of the report's verdicts, measured by simulation (prints JSON on stdout).

Null studies (no pose, intervention, mask or diversification effect) and planted studies (the paper's effect sizes)
of the demo's design go through :func:`handprior.report.findings.study_findings` — the code ``handprior report``
runs — without figures (:mod:`handprior.report.calibration`). Printed per finding id: the share of null studies in
which some instance is ``supported`` / ``contradicted`` / either, and the share of planted instances ``supported``.
Also the check of ``handprior plan``: a paired success difference of 0.30 at the n it recommends, simulated with
the report's own paired test.

    python benchmarks/verdict_calibration.py                       # the full demo's sizes, 400 + 400 studies
    python benchmarks/verdict_calibration.py --write               # also update the report's calibration table
    python benchmarks/verdict_calibration.py --null 40 --planted 40 --main 4 --probe 6 --augment 6
    python benchmarks/verdict_calibration.py --designs composition --write   # only the composition findings

Two designs: ``demo`` (the demo's main study and probes: every finding but the composition ones) and
``composition`` (the nine Table II configurations on the 17 poses, ``handprior.report.composition_calibration``:
the composition findings). ``--write`` with one design keeps the other's rates from the existing file.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time

import numpy as np

from handprior.demo import FULL
from handprior.metrics.power import DEFAULT_ALPHA, DEFAULT_POWER, paired_sample_size
from handprior.metrics.significance import paired_proportions
from handprior.report.calibration import SimulationSizes, calibrate
from handprior.report.composition_calibration import calibrate_composition
from handprior.report.verdict_sections import CALIBRATION_FILE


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--null", type=int, default=400, help="null studies")
    parser.add_argument("--planted", type=int, default=400, help="planted studies")
    parser.add_argument("--main", type=int, default=FULL.eval_episodes, help="main episodes per pose × location")
    parser.add_argument("--probe", type=int, default=FULL.probe_episodes, help="confirmation episodes per location")
    parser.add_argument("--augment", type=int, default=FULL.augment_eval_episodes,
                        help="augmentation confirmation episodes per location")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plan-runs", type=int, default=2000, help="simulated runs of the plan check")
    parser.add_argument("--designs", default="demo,composition", help="demo, composition or both (comma-separated)")
    parser.add_argument("--write", action="store_true", help=f"write the result to {CALIBRATION_FILE}")
    args = parser.parse_args()
    designs = {d.strip() for d in args.designs.split(",")}
    if not designs or designs - {"demo", "composition"}:
        parser.error(f"--designs {args.designs!r}: choose demo, composition or both")
    started = time.perf_counter()
    sizes = SimulationSizes(args.main, args.probe, args.augment)
    if "demo" in designs:
        result = calibrate(sizes, args.null, args.planted, args.seed)
        result["plan_check"] = plan_check(0.30, 0.35, args.plan_runs, args.seed)
    else:
        result = json.loads(CALIBRATION_FILE.read_text())  # the demo design's measured rates, kept
    if "composition" in designs:
        composition = calibrate_composition(sizes, args.null, args.planted, args.seed)
        result["rates"].update(composition.pop("rates"))
        result.setdefault("by_subject", {}).update(composition.pop("by_subject"))
        result["composition"] = {**composition, "design": "the nine Table II configurations on 17 poses × 3 "
                                 "locations × main episodes (handprior.report.composition_calibration)"}
    measured = {"created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "seconds": round(time.perf_counter() - started, 1)}
    # When and how long: for the demo design at the top level, for the composition design in its own entry.
    result.update(measured if "demo" in designs else {})
    if "composition" in designs:
        result["composition"].update(measured if designs == {"composition"} else {})
    text = json.dumps(result, indent=1)
    print(text)
    if args.write:
        CALIBRATION_FILE.write_text(text + "\n")
        print(f"wrote {CALIBRATION_FILE}", file=sys.stderr)


if __name__ == "__main__":
    main()
