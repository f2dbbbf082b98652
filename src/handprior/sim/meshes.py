"""Decimated visual meshes, cached on disk.

Rendering full G1 meshes on a CPU rasteriser is the bottleneck of every camera frame; the visual meshes are
decimated once (collision meshes are left untouched, so physics is unchanged) and cached as ``.npz`` under
``$HANDPRIOR_CACHE`` (default ``~/.cache/handprior``). Entries are keyed by the source file's content hash and
the decimation ratio, written to a temporary file and renamed, so parallel workers may build the cache at once.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handprior import fileio


def cache_dir() -> Path:
    """Root of handprior's on-disk cache."""
    return Path(os.environ.get("HANDPRIOR_CACHE", Path.home() / ".cache" / "handprior"))


@dataclass(frozen=True)
class TriangleMesh:
    """Vertices (n, 3) in the mesh file's frame and units (metres) and triangle indices (m, 3)."""

    vertices: np.ndarray
    faces: np.ndarray


MERGE_DECIMALS = 4
"""Vertices closer than 10^-MERGE_DECIMALS m (0.1 mm) are merged before decimation. STL stores every triangle's
corners separately; merging only exact duplicates leaves hairline seams along which the simplifier may not collapse
edges (the palm, pelvis and torso meshes kept 5–9 k triangles at any ratio), while 0.1 mm is far below a pixel."""


def read_stl(path: Path, decimals: int = 7) -> TriangleMesh:
    """Read a binary or ASCII STL file and merge vertices equal to ``decimals`` decimal places (metres); drop the
    triangles that merging collapses."""
    raw = path.read_bytes()
    if raw[:5].lower() == b"solid" and b"facet" in raw[:512]:
        tokens = raw.split()
        coords = [float(tokens[i + 1 + k]) for i, t in enumerate(tokens) if t == b"vertex" for k in range(3)]
        tri = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    else:
        count = int(np.frombuffer(raw, dtype="<u4", count=1, offset=80)[0])
        record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
        tri = np.frombuffer(raw, dtype=record, count=count, offset=84)["v"].reshape(-1, 3).astype(np.float64)
    vertices, inverse = np.unique(tri.round(decimals), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int32)
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return TriangleMesh(vertices=vertices, faces=faces[keep])


def decimated(path: Path, ratio: float) -> TriangleMesh:
    """``path``'s mesh reduced to about ``ratio`` of its triangles, from the cache when present."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    entry = cache_dir() / "meshes" / f"{path.stem}-{digest}-r{ratio:.3f}-m{MERGE_DECIMALS}.npz"
    if entry.is_file():
        with np.load(entry) as z:
            return TriangleMesh(vertices=z["vertices"], faces=z["faces"])
    import fast_simplification

    mesh = read_stl(path, MERGE_DECIMALS)
    if len(mesh.faces) > 200:
        vertices, faces = fast_simplification.simplify(mesh.vertices, mesh.faces, target_reduction=1.0 - ratio)
        mesh = TriangleMesh(vertices=np.asarray(vertices, dtype=np.float64), faces=np.asarray(faces, dtype=np.int32))
    fileio.atomic_write(entry, lambda f: np.savez(f, vertices=mesh.vertices, faces=mesh.faces))
    return mesh
