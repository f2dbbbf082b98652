"""A pool worker's start-up loads only what every worker needs (benchmarks/worker_startup.py measures it): a
worker of the scripted expert, initialised and with its env built, has not imported torch (≈ 1 s), nor pyarrow or
PyAV, which only the driver (the store) and a recording worker use."""

from __future__ import annotations

import json
import os
import subprocess
import sys


def test_a_scripted_worker_starts_without_torch_pyarrow_or_av():
    script = (
        "import json, sys\n"
        "from handprior.evaluation import worker\n"
        "from handprior.evaluation.rollout import RolloutSettings\n"
        "from handprior.policies.registry import parse_policy_specs\n"
        "[spec] = parse_policy_specs(['scripted'])\n"
        "worker.initialize(worker.WorkerContext(settings=RolloutSettings(image_size=(32, 32)), policies={spec.name: spec}))\n"
        "worker._environment(0)\n"
        "worker._policy(spec.name, 0)\n"
        "print(json.dumps({m: m in sys.modules for m in ('torch', 'pyarrow', 'av', 'mujoco')}))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, env=os.environ)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"torch": False, "pyarrow": False, "av": False,
                                                              "mujoco": True}
