"""Which numerics made a result: the record of this machine, the one precision decision, the differences between two
records, and the record in checkpoints, run manifests and report.json; plus a training step and a policy query under
both precisions, so a developer on a CPU with native bfloat16 also sees what an AVX2-only CPU computes, and back."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from handprior import numerics
from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE, DOF
from handprior.evaluation import store
from handprior.numerics import (
    INFERENCE_PRECISION,
    NATIVE_BF16_FLAGS,
    PRECISION_ENV,
    Numerics,
    checkpoint_numerics,
    choose_precision,
    current_numerics,
    numerics_differences,
    parse_numerics,
)
from handprior.poses.posefile import Pose, PoseSet, save_pose_set

from test_train import config, write_dataset

_register()


def cpuinfo_flags() -> set[str]:
    line = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags"))
    return set(line.partition(":")[2].split())


def test_the_record_describes_this_machine_and_survives_json(monkeypatch):
    monkeypatch.delenv(PRECISION_ENV, raising=False)
    record = current_numerics(choose_precision())
    flags = cpuinfo_flags()
    assert record.cpu_model and record.cpu_model in Path("/proc/cpuinfo").read_text()
    assert set(record.cpu_flags) <= flags and ("avx2" in record.cpu_flags) == ("avx2" in flags)
    assert {f for f in flags if f.startswith(("avx512", "amx"))} <= set(record.cpu_flags)
    assert record.native_bf16 == bool(flags & set(NATIVE_BF16_FLAGS))
    assert record.numpy_version == np.__version__ and record.numpy_blas.split()[0] != "unknown"
    assert record.torch_version == torch.__version__
    assert record.torch_cpu_capability == torch.backends.cpu.get_cpu_capability()
    assert record.torch_blas and "oneDNN" in record.torch_blas
    assert record.precision == ("bf16" if record.native_bf16 else "fp32") and record.precision_reason
    assert Numerics.from_json(json.loads(json.dumps(record.to_json()))) == record
    assert record.precision in record.describe() and record.cpu_model in record.describe()
    assert parse_numerics({"schema": "other"}) is None and parse_numerics(None) is None
    with pytest.raises(ValueError, match="without cpu_model"):
        Numerics.from_json({k: v for k, v in record.to_json().items() if k != "cpu_model"})


def test_a_record_never_imports_torch():
    probe = ("import sys, json; from handprior.numerics import current_numerics; r = current_numerics(); "
             "print(json.dumps([r.torch_version, r.torch_cpu_capability, 'torch' in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == [torch.__version__, None, False]


def test_the_precision_is_one_decision_with_its_reason(monkeypatch):
    monkeypatch.delenv(PRECISION_ENV, raising=False)
    automatic = choose_precision()
    assert automatic.precision == ("bf16" if numerics.native_bf16() else "fp32")
    assert ("native bfloat16" in automatic.reason) == (automatic.precision == "bf16")
    assert choose_precision("bf16") == numerics.PrecisionChoice("bf16", "requested (train --precision bf16)")
    for forced in ("fp32", "bf16"):
        monkeypatch.setenv(PRECISION_ENV, forced)
        assert choose_precision() == numerics.PrecisionChoice(forced, f"forced by {PRECISION_ENV}={forced}")
    assert choose_precision("fp32").precision == "fp32", "an explicit --precision beats the variable"
    assert choose_precision(device="cuda").precision == "fp32"
    monkeypatch.setenv(PRECISION_ENV, "fp16")
    with pytest.raises(ValueError, match=f"{PRECISION_ENV} 'fp16'"):
        choose_precision()


def test_differences_name_what_can_change_results_and_nothing_else():
    bf16 = Numerics(precision="bf16", precision_reason="native bfloat16 on this CPU (amx_bf16)", cpu_model="Xeon",
                    cpu_flags=("amx_bf16", "avx2", "avx512f"), native_bf16=True, numpy_version="2.4.6",
                    numpy_blas="openblas 0.3.31 (SkylakeX kernels)", torch_version="2.13.0",
                    torch_cpu_capability="AVX512", torch_blas="mkl, oneDNN v3.12.0", python_version="3.11.7")
    assert numerics_differences(bf16, bf16) == []
    assert numerics_differences(bf16, dataclasses.replace(bf16, precision_reason="forced by X")) == []
    avx2 = dataclasses.replace(bf16, precision="fp32", precision_reason="no amx_bf16", cpu_model="EPYC",
                               cpu_flags=("avx2",), native_bf16=False, torch_cpu_capability="AVX2")
    assert numerics_differences(bf16, avx2) == [
        "precision: bf16 (native bfloat16 on this CPU (amx_bf16)) vs fp32 (no amx_bf16)",
        "cpu_model: Xeon vs EPYC",
        "cpu_flags: amx_bf16, avx512f only in the first, none only in the second",
        "native_bf16: True vs False",
        "torch_cpu_capability: AVX512 vs AVX2",
    ]
    unread = dataclasses.replace(bf16, torch_cpu_capability=None, torch_blas=None, precision=None,
                                 precision_reason=None)
    assert numerics_differences(bf16, unread) == [], "a field one record did not read is no difference"


def test_a_run_resumed_on_other_numerics_says_so():
    here = current_numerics()
    other = dataclasses.replace(here, cpu_model="another CPU")
    first = store.manifest_numerics({}, here)
    assert first == {"numerics": here.to_json(), "numerics_resumed": []}
    assert store.manifest_numerics(first, here) == first
    resumed = store.manifest_numerics(first, other)
    assert resumed == {"numerics": here.to_json(), "numerics_resumed": [other.to_json()]}
    assert store.manifest_numerics(resumed, other) == resumed


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "wrist", lengths=(10, 12))


@pytest.fixture(scope="module")
def trained_both(dataset, tmp_path_factory) -> dict:
    """The same two-step training (same seed, data and batches) forced to each precision by the variable."""
    from handprior.training.trainer import load_mixture, train

    out = {}
    with pytest.MonkeyPatch.context() as mp:
        for precision in ("fp32", "bf16"):
            mp.setenv(PRECISION_ENV, precision)
            cfg = config(tmp_path_factory.mktemp(precision) / "ck", str(dataset), steps=2, batch_size=4)
            out[precision] = (cfg, train(cfg, *load_mixture(cfg)))
    return out


def test_a_training_step_and_a_policy_query_run_under_both_precisions(trained_both):
    from handprior.policies.builtin import BuiltinPolicy
    from handprior.training.trainer import read_training_state

    obs = {"agent_pos": DEFAULT_POSE.astype(np.float32), "task": "pick up the apple",
           "pixels": {c: np.full((32, 32, 3), 90, np.uint8) for c in ("cam_high", "cam_left_wrist", "cam_right_wrist")}}
    actions = {}
    for precision, (cfg, result) in trained_both.items():
        recorded = parse_numerics(checkpoint_numerics(cfg.out))
        assert recorded.precision == precision and recorded.precision_reason == f"forced by {PRECISION_ENV}={precision}"
        assert read_training_state(cfg.out)["settings"]["precision"] == precision
        assert np.isfinite(result.losses).all() and len(result.losses) == 2
        actions[precision] = BuiltinPolicy.load(cfg.out).act(obs)
        assert actions[precision].shape == (2, DOF) and np.isfinite(actions[precision]).all()
    fp32, bf16 = (trained_both[p][1].losses for p in ("fp32", "bf16"))
    # bf16 autocast really ran (its rounding moves the first loss), and it trains the same model: the first losses
    # (same weights, same batch) agree to bfloat16's ~3 significant digits
    assert fp32[0] != bf16[0] and bf16[0] == pytest.approx(fp32[0], rel=2e-2)
    assert np.abs(actions["fp32"] - actions["bf16"]).max() < 0.05


@pytest.mark.slow
def test_eval_manifests_and_the_report_carry_the_numerics(trained_both, tmp_path):
    """A built-in policy end to end (an eval and a report: ~10 s idle, 45 s on a loaded machine); tests/test_report.py
    checks the same fields on the scripted experts' runs in the default suite."""
    cfg, _ = trained_both["bf16"]
    poses = save_pose_set(PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})]), tmp_path / "poses.json")
    runner = CliRunner()
    run = tmp_path / "run"
    result = runner.invoke(app, [str(a) for a in (
        "eval", "--policy", f"w=builtin:{cfg.out}", "--poses", poses, "--locations", "left", "--episodes", 1,
        "--max-steps", 4, "--image-size", 32, "--workers", 1, "--no-representations", "--out", run)])
    assert result.exit_code == 0, result.output
    manifest = store.read_manifest(run)
    recorded = parse_numerics(manifest["numerics"])
    assert (recorded.precision, recorded.precision_reason) == (INFERENCE_PRECISION.precision, INFERENCE_PRECISION.reason)
    assert recorded.cpu_model == current_numerics().cpu_model and manifest["numerics_resumed"] == []
    report = tmp_path / "report.html"
    result = runner.invoke(app, ["report", str(run), "--out", str(report)])
    assert result.exit_code == 0, result.output
    section = json.loads(report.with_suffix(".json").read_text())["sections"]["manifests"]
    assert section["runs"][0]["manifest"]["numerics"] == manifest["numerics"]
    assert parse_numerics(section["trainings"]["w"]).precision == "bf16"
    assert parse_numerics(section["numerics"]).cpu_model == recorded.cpu_model
    html = report.read_text()
    assert f"bf16 (forced by {PRECISION_ENV}=bf16)" in html, "the policy's training precision is on the page"
    assert f"fp32 ({INFERENCE_PRECISION.reason})" in html
