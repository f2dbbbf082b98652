"""The bytes a GR00T inference server exchanges: msgpack messages, ``.npy`` arrays, modality configs, JPEG frames.

Requests and replies are msgpack maps. ndarrays travel in one of two encodings (:data:`ARRAY_ENCODINGS`):

``npy`` (GR00T N1.5 and N1.6 until early 2026): ``{"__ndarray_class__": True, "as_npy": <np.save bytes>}``,
    loaded with ``allow_pickle=False``;
``msgpack-numpy`` (later N1.6 servers, serialised with the ``msgpack_numpy`` package): ``{b"nd": True, b"type":
    "<f4", b"kind": b"", b"shape": [...], b"data": <raw bytes>}``, rebuilt with ``np.frombuffer``.

Replies are decoded in either encoding; requests are sent in the one the server reads. Nothing received is ever
unpickled: a pickled reply (e.g. a server that still uses a torch/pickle serializer), an ``npy`` array that
needs pickle and a ``msgpack-numpy`` object array (``kind`` ``O``, which that package unpickles) are refused
with :class:`~handprior.policies.errors.PolicyProtocolError`.

A modality config arrives as ``{"__ModalityConfig_class__": True, "as_json": ...}`` (``npy`` servers; N1.5 sends
the JSON as a string, N1.6 as the object itself) or ``{"__ModalityConfig__": True, "as_json": {...}}``
(``msgpack-numpy`` servers): clues :mod:`handprior.policies.groot` reads the server's layout and encoding from.

JPEG frames (:func:`jpeg_frame`) are what GR00T N1.5's robot client sends when it encodes video: the server
decodes them with OpenCV (``cv2.imdecode(..., IMREAD_COLOR)``), which returns the channels in BGR order, and
GR00T's client encodes its RGB frames with ``cv2.imencode``, which takes BGR. The two swaps cancel, so the model
sees the RGB array the client had. :func:`jpeg_frame` writes the same bytes' meaning with Pillow: it stores the
channel-reversed array as an RGB JPEG, so OpenCV on the server decodes exactly the original RGB order.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from typing import Any, Mapping

import msgpack
import numpy as np
from PIL import Image

from handprior.policies.errors import PolicyProtocolError

ARRAY_ENCODINGS = ("npy", "msgpack-numpy")
"""How ndarrays travel (see the module docstring)."""
JPEG_QUALITY_RANGE = (1, 100)
"""libjpeg's quality scale, as OpenCV's ``IMWRITE_JPEG_QUALITY`` and Pillow use it (OpenCV's default is 95)."""


@dataclass(frozen=True)
class ModalityConfig:
    """One modality of a server's ``get_modality_config`` reply.

    Attributes:
        delta_indices: time offsets (dataset frames) the modality spans; ``(0,)`` is the current frame only,
            and for ``action`` its length is the chunk horizon.
        modality_keys: the keys of the modality, as the server names them (``video.rs_view`` in N1.5,
            ``rs_view`` in N1.6).
        fields: every field the server sent, as decoded JSON (hashed into the provenance).
        json_object: the server sent the JSON as an object (N1.6 servers) rather than a string (N1.5).
        array_encoding: the encoding of the server whose marker it came with (:data:`ARRAY_ENCODINGS`).
    """

    delta_indices: tuple[int, ...]
    modality_keys: tuple[str, ...]
    fields: Mapping[str, Any]
    json_object: bool = False
    array_encoding: str = "npy"

    def bare_keys(self, prefix: str) -> tuple[str, ...]:
        """``modality_keys`` without N1.5's ``"<prefix>."`` prefix, so both layouts compare alike."""
        return tuple(key.removeprefix(prefix + ".") for key in self.modality_keys)


def encode(obj: Any) -> Any:
    """msgpack ``default`` hook of ``npy`` servers: ndarrays as ``.npy`` bytes."""
    if isinstance(obj, np.ndarray):
        buffer = io.BytesIO()
        np.save(buffer, obj, allow_pickle=False)
        return {"__ndarray_class__": True, "as_npy": buffer.getvalue()}
    raise TypeError(f"cannot send a {type(obj).__name__} to a GR00T server")


def encode_msgpack_numpy(obj: Any) -> Any:
    """msgpack ``default`` hook of ``msgpack-numpy`` servers: ndarrays as dtype, shape and raw bytes."""
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "biuf":
        obj = np.ascontiguousarray(obj)
        return {b"nd": True, b"type": obj.dtype.str, b"kind": b"", b"shape": list(obj.shape), b"data": obj.tobytes()}
    raise TypeError(f"cannot send a {type(obj).__name__} to a GR00T server")


def _msgpack_numpy_array(obj: dict) -> Any:
    if obj.get(b"kind", b"") not in (b"", ""):
        raise PolicyProtocolError(
            f"a msgpack-numpy array of kind {obj.get(b'kind')!r} in the reply needs pickle (or a record dtype); "
            "refused — handprior never unpickles network payloads")
    try:
        dtype = np.dtype(obj[b"type"].decode() if isinstance(obj[b"type"], bytes) else obj[b"type"])
        if dtype.kind not in "biuf":
            raise ValueError(f"dtype {dtype} is not numeric")
        values = np.frombuffer(obj[b"data"], dtype=dtype)
        return values.reshape(obj[b"shape"]) if obj[b"nd"] is True else values[0]
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyProtocolError(f"a msgpack-numpy array in the reply is malformed ({exc})") from None


def _decode_custom(obj: dict) -> Any:
    if b"nd" in obj:
        return _msgpack_numpy_array(obj)
    if "__ndarray_class__" in obj:
        raw = obj.get("as_npy")
        if not isinstance(raw, bytes):
            raise PolicyProtocolError("an ndarray in the reply carries no as_npy bytes")
        try:
            array = np.load(io.BytesIO(raw), allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise PolicyProtocolError(
                f"an ndarray in the reply is not a .npy array loadable without pickle ({exc}); refused — "
                "handprior never unpickles network payloads"
            ) from None
        if not isinstance(array, np.ndarray):  # np.load also opens .npz archives
            raise PolicyProtocolError("an ndarray in the reply is not a single .npy array")
        return array
    if "__ModalityConfig_class__" in obj or "__ModalityConfig__" in obj:
        raw = obj.get("as_json")
        try:
            fields = json.loads(raw) if isinstance(raw, str) else raw
        except ValueError as exc:
            raise PolicyProtocolError(f"a modality config is not valid JSON: {exc}") from None
        if not isinstance(fields, dict):
            raise PolicyProtocolError(f"a modality config is {type(fields).__name__}, expected a JSON object")
        delta, keys = fields.get("delta_indices"), fields.get("modality_keys")
        if not (isinstance(delta, list) and all(isinstance(d, int) for d in delta)):
            raise PolicyProtocolError(f"a modality config has bad delta_indices {delta!r}")
        if not (isinstance(keys, list) and keys and all(isinstance(k, str) for k in keys)):
            raise PolicyProtocolError(f"a modality config has bad modality_keys {keys!r}")
        return ModalityConfig(delta_indices=tuple(delta), modality_keys=tuple(keys), fields=fields,
                              json_object=not isinstance(raw, str),
                              array_encoding="npy" if "__ModalityConfig_class__" in obj else "msgpack-numpy")
    return obj


def _looks_pickled(message: bytes) -> bool:
    # A pickle of protocol 2+ opens with PROTO (0x80) and the protocol number; torch.save writes a zip
    # archive. Neither is valid msgpack (0x80 is an empty map, which must then be the whole message).
    pickle_header = len(message) >= 2 and message[0] == 0x80 and 2 <= message[1] <= 5
    return pickle_header or message.startswith(b"PK\x03\x04")


def pack(request: Mapping[str, Any], array_encoding: str = "npy") -> bytes:
    """A request as msgpack bytes, its arrays in ``array_encoding`` (:data:`ARRAY_ENCODINGS`)."""
    return msgpack.packb(request, default=encode if array_encoding == "npy" else encode_msgpack_numpy)


def unpack(message: bytes) -> Any:
    """A reply decoded (arrays and modality configs included); :class:`PolicyProtocolError` if it is not msgpack
    or needs pickle."""
    if _looks_pickled(message):
        raise PolicyProtocolError(
            "the reply is a pickled payload (a torch/pickle serializer?); refused — handprior never unpickles "
            "network payloads: run a server that speaks msgpack"
        )
    try:
        return msgpack.unpackb(message, object_hook=_decode_custom)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise PolicyProtocolError(f"the reply is not valid msgpack ({type(exc).__name__}: {exc})") from None


def jpeg_frame(image: np.ndarray, quality: int) -> bytes:
    """One uint8 (H, W, 3) RGB frame as the JPEG bytes GR00T's N1.5 robot client sends (see the module docstring:
    OpenCV on the server decodes them to this RGB array, up to JPEG's loss)."""
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image[..., ::-1])).save(buffer, format="JPEG", quality=int(quality))
    return buffer.getvalue()
