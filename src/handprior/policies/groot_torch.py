"""The wire format of the GR00T N1.5 release server (tag ``n1.5-release``, June 2025), spoken without unpickling.

That release's ``gr00t/eval/service.py`` serialises every request and reply with its ``TorchSerializer``:
``torch.save`` of the message, read back with ``torch.load(..., weights_only=False)``, and answers the bytes
``b"ERROR"`` (no message) to any exception, including a request it cannot load (e.g. msgpack).

handprior writes its requests with ``torch.save`` too (the server reads any pickle), and reads replies with
``torch.load(..., weights_only=True)``: torch's restricted unpickler, which builds only tensors, containers and
primitives, plus the globals allowed here — numpy's array reconstruction (``_reconstruct`` under its numpy 1 and
numpy 2 module names, ``ndarray``, ``dtype`` and the numeric dtype classes). None of them runs code or imports a module; any other global
(a class, a function such as ``open``) is refused before it is called. Arrays of other than numeric dtypes are
refused after loading. torch is imported only when a server speaks this format.
"""

from __future__ import annotations

import io
import re
from typing import Any, Mapping

import numpy as np

from handprior.policies.errors import PolicyProtocolError

RELEASE = "GR00T N1.5 release server (TorchSerializer)"
"""How errors name the server this module speaks to."""
ERROR_REPLY = b"ERROR"
"""What that server answers to every exception (msgpack servers answer ``{"error": ...}``)."""

_UNSUPPORTED_GLOBAL = re.compile(r"Unsupported global: GLOBAL (\S+)")


_NUMERIC_TYPECODES = "?" + np.typecodes["AllInteger"] + np.typecodes["Float"]
"""bool, the integers and the floats: the dtypes whose classes a reply's arrays may use."""


def _array_globals() -> list:
    """The globals a ``torch.save``'d ndarray needs: its reconstruct function (numpy 2 names it
    ``numpy._core.multiarray._reconstruct``, numpy 1 — N1.5 pins 1.26 — ``numpy.core.multiarray._reconstruct``),
    ``ndarray``, ``dtype`` and the class of its (numeric) dtype, whose state the unpickler sets."""
    reconstruct = np.ndarray.__reduce__(np.zeros(0))[0]  # the function itself, whatever this numpy calls it
    dtype_classes = {type(np.dtype(code)) for code in _NUMERIC_TYPECODES}
    return [(reconstruct, f"numpy.{core}.multiarray._reconstruct") for core in ("core", "_core")] + [
        np.ndarray, np.dtype, *dtype_classes]


def _torch():
    """torch, if it can load with an allowlist of (object, pickled name) pairs (torch 2.6 and later)."""
    import torch

    major, minor = (int(part) for part in torch.__version__.split(".")[:2])
    if (major, minor) < (2, 6):
        raise PolicyProtocolError(
            f"the server is a {RELEASE}, whose replies handprior reads with torch.load(weights_only=True) and numpy's "
            f"array types allowed, which needs torch 2.6 or later (this is {torch.__version__}): upgrade torch, or "
            "run a GR00T server that speaks msgpack (N1.5 after June 2025, N1.6)")
    return torch


def pack_torch(request: Mapping[str, Any]) -> bytes:
    """A request as the release server reads it: ``torch.save`` bytes (ndarrays pickled as numpy pickles them)."""
    torch = _torch()

    buffer = io.BytesIO()
    torch.save(dict(request), buffer)
    return buffer.getvalue()


def unpack_torch(message: bytes) -> Any:
    """A ``torch.save``'d reply, loaded with ``weights_only=True`` and numpy arrays allowed; tensors become
    ndarrays. :class:`PolicyProtocolError` names any other global the reply needs (it is never loaded)."""
    torch = _torch()

    try:
        with torch.serialization.safe_globals(_array_globals()):
            reply = torch.load(io.BytesIO(message), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError or ValueError for what it refuses
        found = _UNSUPPORTED_GLOBAL.search(str(exc))
        if found:
            raise PolicyProtocolError(
                f"the reply needs {found.group(1)}, which is neither a tensor nor a numeric array; refused without "
                "loading it (torch.load weights_only=True) — handprior never unpickles network payloads") from None
        raise PolicyProtocolError(f"the reply is not a torch.save archive loadable with weights_only=True "
                                  f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    return _arrays(reply, torch)


def _arrays(value: Any, torch) -> Any:
    """``value`` with tensors as ndarrays; :class:`PolicyProtocolError` for an array that is not numeric."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise PolicyProtocolError(f"an array in the reply has dtype {value.dtype}, expected a numeric dtype")
        return value
    if isinstance(value, dict):
        return {key: _arrays(item, torch) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_arrays(item, torch) for item in value)
    return value
