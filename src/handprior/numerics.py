"""Which numerics made a result: precision, torch and numpy with their BLAS, and the CPU they ran on.

Floating-point results differ in their last bits from one CPU to another (the BLAS kernels a CPU gets, an SVD's
rounding), and training differs by more: it runs bfloat16 autocast where the CPU has native bfloat16 (AMX or
AVX-512-BF16) and float32 elsewhere, so the same ``handprior demo`` trains other weights on another machine. Every
run manifest, checkpoint and report records a :class:`Numerics`, and :func:`numerics_differences` says what tells
two apart.

The training precision is decided once, by :func:`choose_precision`: an explicit request (``train --precision``),
else ``$HANDPRIOR_PRECISION`` (``fp32`` forces float32 on a bf16 machine, so its developer sees what an AVX2-only
machine computes), else bf16 exactly where the CPU has native bfloat16.

torch's kernels are read only when torch is already loaded: a record never imports it (the report and the metrics
never load torch, and importing it costs an eval's main process seconds). Where it is not loaded they follow from
the record anyway: torch dispatches to AVX512 or AVX2 kernels by the CPU flags, and its BLAS is that of its build.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Literal, Mapping

from handprior.errors import InputError

Precision = Literal["fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = ("fp32", "bf16")
PRECISION_ENV = "HANDPRIOR_PRECISION"
"""``fp32`` or ``bf16``: the training precision when ``train --precision`` is not given (any machine)."""
NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")
"""CPU flags (``/proc/cpuinfo``) of native bfloat16 arithmetic, on which oneDNN runs bf16 kernels; elsewhere it
emulates bfloat16 (converting around float32 kernels), which is slower than float32."""
NUMERICS_FILE = "numerics.json"
"""A checkpoint directory's record of the numerics it was trained with."""
SCHEMA = "handprior.numerics/1"


@dataclass(frozen=True)
class PrecisionChoice:
    """A precision and why it was used."""

    precision: Precision
    reason: str


INFERENCE_PRECISION = PrecisionChoice("fp32", "policy queries run float32 (the built-in policy does not autocast)")


@dataclass(frozen=True)
class Numerics:
    """The numerics of one process.

    Attributes:
        precision: ``fp32`` or ``bf16`` (training: autocast forward pass), ``None`` for a process that ran no model.
        precision_reason: why (:func:`choose_precision`), ``None`` with ``precision``.
        cpu_model: ``model name`` of ``/proc/cpuinfo`` (elsewhere :func:`platform.processor`).
        cpu_flags: the CPU's flags that choose kernels: avx, avx2, fma, f16c, avx512*, avx_vnni*, amx*.
        native_bf16: whether the CPU has :data:`NATIVE_BF16_FLAGS`.
        numpy_version, numpy_blas: numpy and the BLAS it calls (threadpoolctl's view of the loaded library when
            installed, with the kernel architecture it picked; else numpy's build configuration).
        torch_version: ``None`` when torch is not installed.
        torch_cpu_capability: the vector ISA torch's CPU kernels dispatch to (``AVX2``, ``AVX512``, ...); ``None``
            when torch was not loaded in the process or is not installed.
        torch_blas: the BLAS torch was built with and its oneDNN version; ``None`` as above.
        python_version: the interpreter's.
    """

    precision: Precision | None
    precision_reason: str | None
    cpu_model: str
    cpu_flags: tuple[str, ...]
    native_bf16: bool
    numpy_version: str
    numpy_blas: str
    torch_version: str | None
    torch_cpu_capability: str | None
    torch_blas: str | None
    python_version: str

    def to_json(self) -> dict:
        return {"schema": SCHEMA, **asdict(self), "cpu_flags": list(self.cpu_flags)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Numerics:
        """The record of :meth:`to_json` (``ValueError`` naming what is missing or of another schema)."""
        if data.get("schema") != SCHEMA:
            raise ValueError(f"not a {SCHEMA} record (schema {data.get('schema')!r})")
        names = [f.name for f in fields(cls)]
        missing = [name for name in names if name not in data]
        if missing:
            raise ValueError(f"{SCHEMA} record without {', '.join(missing)}")
        values = {name: data[name] for name in names}
        return cls(**{**values, "cpu_flags": tuple(values["cpu_flags"])})

    def describe(self) -> str:
        """One line for a report: ``bf16 (native bfloat16 …) · AMD EPYC (avx2, fma) · torch 2.13.0 (AVX2, mkl …) ·
        numpy 2.4.6 (scipy-openblas …)``."""
        precision = "no model precision" if self.precision is None else f"{self.precision} ({self.precision_reason})"
        torch = "torch not installed" if self.torch_version is None else f"torch {self.torch_version}"
        if self.torch_cpu_capability is not None:
            torch += f" ({self.torch_cpu_capability}, {self.torch_blas})"
        return " · ".join([precision, f"{self.cpu_model} ({', '.join(self.cpu_flags) or 'no vector flags'})",
                           torch, f"numpy {self.numpy_version} ({self.numpy_blas})"])


def cpu_description() -> tuple[str, tuple[str, ...]]:
    """(model name, the flags that choose kernels) of this machine's CPU."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:  # not Linux
        return platform.processor() or platform.machine(), ()
    model, flags = platform.machine(), set()
    for line in lines:
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            model = value.strip()
        elif key.strip() == "flags":
            flags = set(value.split())
            break  # every core lists the same; model name comes first
    kept = sorted(f for f in flags if f in ("avx", "avx2", "fma", "f16c") or f.startswith(("avx512", "avx_vnni", "amx")))
    return model, tuple(kept)


def native_bf16() -> bool:
    """Whether this CPU has native bfloat16 arithmetic (:data:`NATIVE_BF16_FLAGS`)."""
    return bool(set(cpu_description()[1]) & set(NATIVE_BF16_FLAGS))


def choose_precision(requested: str | None = None, device: str = "cpu") -> PrecisionChoice:
    """The training precision and why: ``requested`` (``train --precision``), else :data:`PRECISION_ENV`, else
    bf16 exactly where the CPU has native bfloat16 and torch has oneDNN. On CUDA the trainer autocasts nothing.

    The bf16 recipe reached 154/160 closed-loop successes on pose01–08 × L/R (96.2 %, Wilson [92.1, 98.3]) against
    the fp32 recipe's 151/160 (94.4 % [89.7, 97.0]), at about 1.24× the samples per CPU-second on a CPU with AMX.
    """
    if device == "cuda":
        return PrecisionChoice("fp32", "cuda: the trainer autocasts only on the CPU")
    forced = os.environ.get(PRECISION_ENV) or None
    for value, source, reason in ((requested, "--precision", f"requested (train --precision {requested})"),
                                  (forced, PRECISION_ENV, f"forced by {PRECISION_ENV}={forced}")):
        if value is not None:
            if value not in PRECISIONS:
                raise InputError(f"{source} {value!r}: use one of {', '.join(PRECISIONS)}")
            return PrecisionChoice(value, reason)
    if not native_bf16():
        return PrecisionChoice("fp32", "no amx_bf16 or avx512_bf16 on this CPU: bf16 would be emulated")
    import torch

    if not torch.backends.mkldnn.is_available():
        return PrecisionChoice("fp32", "torch was built without oneDNN, which runs the bf16 kernels")
    flags = [f for f in cpu_description()[1] if f in NATIVE_BF16_FLAGS]
    return PrecisionChoice("bf16", f"native bfloat16 on this CPU ({', '.join(flags)})")


def numpy_blas() -> str:
    """The BLAS numpy calls: threadpoolctl's record of the loaded library when installed, else numpy's build."""
    import numpy as np

    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        threadpool_info = None
    if threadpool_info is not None:
        loaded = [lib for lib in threadpool_info() if lib.get("user_api") == "blas"]
        # a wheel's own copy lives in numpy.libs; a conda numpy links the environment's library
        loaded.sort(key=lambda lib: "numpy" not in str(lib.get("filepath", "")))
        if loaded:
            lib = loaded[0]
            return f"{lib.get('internal_api')} {lib.get('version')} ({lib.get('architecture')} kernels)"
    blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
    built = " ".join(blas.get("openblas configuration", "").split())
    return f"{blas.get('name', 'unknown')} {blas.get('version', '')}".strip() + (f" ({built})" if built else "")


def _torch_details() -> tuple[str, str]:
    """(CPU capability torch dispatches to, ``BLAS_INFO`` and oneDNN version of its build)."""
    import torch

    words = torch.__config__.show().replace(",", " ").split()
    blas = next((word.split("=", 1)[1] for word in words if word.startswith("BLAS_INFO=")), "unknown")
    onednn = next((after for word, after in zip(words, words[1:]) if word == "MKL-DNN"), None)  # "v3.12.0"
    return torch.backends.cpu.get_cpu_capability(), blas + (f", oneDNN {onednn}" if onednn else ", no oneDNN")


def current_numerics(choice: PrecisionChoice | None = None) -> Numerics:
    """This process's :class:`Numerics`, with ``choice`` the precision it ran its model at (``None``: no model).
    torch's version comes from the installed package's metadata; its kernels are read only if torch is loaded."""
    import numpy as np

    model, flags = cpu_description()
    try:
        torch_version = importlib.metadata.version("torch")
    except importlib.metadata.PackageNotFoundError:
        torch_version = None
    capability, blas = _torch_details() if "torch" in sys.modules else (None, None)
    return Numerics(
        precision=None if choice is None else choice.precision,
        precision_reason=None if choice is None else choice.reason,
        cpu_model=model,
        cpu_flags=flags,
        native_bf16=bool(set(flags) & set(NATIVE_BF16_FLAGS)),
        numpy_version=np.__version__,
        numpy_blas=numpy_blas(),
        torch_version=torch_version,
        torch_cpu_capability=capability,
        torch_blas=blas,
        python_version=platform.python_version() or sys.version.split()[0],
    )


def numerics_differences(a: Numerics, b: Numerics) -> list[str]:
    """What differs between two records that can change results, one line each (``field: A vs B``); empty when
    nothing does. A field one record left unread (``None``: torch not read, no model run) is not a difference,
    nor is the reason for the same precision."""
    found = []
    for f in fields(Numerics):
        if f.name == "precision_reason":
            continue
        left, right = getattr(a, f.name), getattr(b, f.name)
        if left is None or right is None or left == right:
            continue
        if f.name == "cpu_flags":
            only_a, only_b = sorted(set(left) - set(right)), sorted(set(right) - set(left))
            found.append(f"cpu_flags: {', '.join(only_a) or 'none'} only in the first, "
                         f"{', '.join(only_b) or 'none'} only in the second")
        elif f.name == "precision":
            found.append(f"precision: {left} ({a.precision_reason}) vs {right} ({b.precision_reason})")
        else:
            found.append(f"{f.name}: {left} vs {right}")
    return found


def parse_numerics(data: Any) -> Numerics | None:
    """The record in ``data`` (a manifest's ``numerics``), or ``None`` for a run or checkpoint made before numerics
    were recorded (or an unreadable record)."""
    try:
        return Numerics.from_json(data)
    except (ValueError, AttributeError, TypeError):
        return None


def describe_numerics(data: Any) -> str:
    """:meth:`Numerics.describe` of ``data``'s record, or ``not recorded``."""
    record = parse_numerics(data)
    return "not recorded" if record is None else record.describe()


def checkpoint_numerics(directory: str | Path) -> dict | None:
    """A checkpoint directory's :data:`NUMERICS_FILE` as JSON, ``None`` when it has none (trained before numerics
    were recorded) or it is unreadable."""
    import json

    try:
        return json.loads((Path(directory) / NUMERICS_FILE).read_text())
    except (OSError, ValueError):
        return None
