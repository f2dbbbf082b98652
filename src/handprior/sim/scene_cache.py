"""The compiled scene, cached on disk as MJB, so that a worker loads it instead of compiling it (≈ 1 s a process).

An entry is ``$HANDPRIOR_CACHE/scenes/<key>.mjb`` (default ``~/.cache/handprior``, beside the decimated meshes
of :mod:`handprior.sim.meshes`), written by ``mujoco.mj_saveModel`` to a temporary file and renamed into place
(:mod:`handprior.fileio`; a miss costs ≈ 0.4 s more than the compile), so workers that start at once may all
miss, compile and write the same entry; readers never see a partial file. ``HANDPRIOR_SCENE_CACHE=off`` (or
``0``) compiles every time and writes nothing.

The key is a SHA-256 of everything that determines the compiled model:

* the :class:`~handprior.sim.scene.SceneConfig` (image size, mesh ratio, timestep, task);
* the Menagerie XML's text and the bytes of every asset file it references (meshes, textures, height fields);
* the source files of every handprior module that builds the scene (:data:`SCENE_SOURCES`: the scene, the
  layout, the tasks, the embodiment, the vocabulary, the mesh decimator ...): a change to any of them misses;
* the versions of mujoco (the MJB format and the compiler), numpy and fast_simplification (the decimator);
* for a *variant* of the scene — a model compiled from an edited spec, such as the scripted expert's planner
  model (:func:`handprior.sim.expert.planner_model`) — the source files of the code that edits it.

Not the XML the spec would generate: ``MjSpec.to_xml`` compiles the spec first, which costs as much as the compile
it would save. Hashing the inputs of the construction instead is as sound as long as :data:`SCENE_SOURCES` names
every module the construction runs; ``tests/test_scene_cache.py`` builds the scene of every task in a fresh
process and fails if it loads a handprior module that is not listed.

At most :data:`MAX_ENTRIES` entries are kept (≈ 98 MB each, most of it the full-resolution collision meshes and
their BVH): after a write, the least recently used beyond that are deleted.
"""

from __future__ import annotations

import hashlib
import os
import re
from importlib import metadata
from pathlib import Path
from typing import Callable

from handprior import fileio

SCENE_CACHE_ENV = "HANDPRIOR_SCENE_CACHE"
"""Set to ``off`` or ``0`` to compile the scene every time (no reads, no writes)."""
MAX_ENTRIES = 12
"""Compiled scenes kept on disk (one per scene configuration and code version)."""
KEY_VERSION = "1"
"""Bumped when what the key covers changes."""
SCENE_SOURCES = (
    "__init__.py", "embodiment.py", "errors.py", "fileio.py", "menagerie.py", "vocabulary.py",
    "sim/__init__.py", "sim/labels.py", "sim/layout.py", "sim/meshes.py", "sim/registration.py", "sim/scene.py",
    "sim/scene_cache.py", "sim/tasks/__init__.py", "sim/tasks/base.py", "sim/tasks/nonpick.py", "sim/tasks/pick.py",
)
"""Source files (relative to the handprior package) of every module the scene construction loads."""
_PACKAGE = Path(__file__).resolve().parents[1]


def enabled() -> bool:
    """Whether the cache is on (``$HANDPRIOR_SCENE_CACHE`` is not ``off``/``0``/``false``/``no``)."""
    return os.environ.get(SCENE_CACHE_ENV, "").strip().lower() not in ("off", "0", "false", "no")


def entry_path(key: str) -> Path:
    """Where the compiled scene of ``key`` is stored."""
    from handprior.sim.meshes import cache_dir

    return cache_dir() / "scenes" / f"{key}.mjb"


def _asset_files(robot_xml: Path) -> list[Path]:
    """The Menagerie XML and every file it references (``<include>``d XML, meshes, textures, height fields),
    resolved as MuJoCo does (against ``meshdir`` / ``texturedir`` / the model's directory)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(robot_xml))
    base = robot_xml.parent
    text = robot_xml.read_text()
    files = [robot_xml] + [base / name for name in re.findall(r'<include\s+file="([^"]+)"', text)]
    for elements, directory in ((spec.meshes, spec.meshdir), (spec.textures, spec.texturedir),
                                (spec.hfields, spec.meshdir)):
        files += [base / directory / e.file for e in elements if e.file]
    return files


def scene_key(config, variant: tuple[str, ...] = ()) -> str:
    """The cache key of the scene built from ``config`` (a :class:`~handprior.sim.scene.SceneConfig`), or of its
    variant compiled by the code in the ``variant`` source files (relative to the handprior package)."""
    import mujoco

    from handprior.menagerie import robot_xml

    digest = hashlib.sha256()

    def add(label: str, data: bytes) -> None:
        digest.update(f"{label}\0{len(data)}\0".encode())
        digest.update(data)

    add("key", KEY_VERSION.encode())
    add("config", repr(config).encode())
    for package in ("numpy", "fast_simplification"):
        add(package, metadata.version(package).encode())
    add("mujoco", mujoco.__version__.encode())
    xml = robot_xml()
    for path in _asset_files(xml):
        add(f"asset {path.relative_to(xml.parent)}", path.read_bytes())
    for name in SCENE_SOURCES:
        add(f"source {name}", (_PACKAGE / name).read_bytes())
    for name in variant:
        add(f"variant {name}", (_PACKAGE / name).read_bytes())
    return digest.hexdigest()[:32]


def load_or_compile(config, compile_scene: Callable[[], object], variant: tuple[str, ...] = ()):
    """The compiled scene of ``config`` (or its ``variant``, see :func:`scene_key`): loaded from its cache entry,
    or ``compile_scene()`` then stored.

    An unreadable entry (e.g. written by another mujoco build) is compiled again and replaced.
    """
    import mujoco

    if not enabled():
        return compile_scene()
    path = entry_path(scene_key(config, variant))
    if path.is_file():
        try:
            model = mujoco.MjModel.from_binary_path(str(path))
        except (ValueError, OSError):  # a damaged or foreign entry: rebuilt below
            pass
        else:
            _touch(path)
            return model
    model = compile_scene()
    # All or nothing, but not fsynced: a crash may lose an entry (it is compiled again), never leave half of one.
    with fileio.atomic_path(path, durable=False) as tmp:
        mujoco.mj_saveModel(model, str(tmp), None)
    _prune(path.parent)
    return model


def _touch(path: Path) -> None:
    """Mark ``path`` recently used (the pruning order); another process may have just pruned it."""
    try:
        os.utime(path)
    except OSError:
        pass


def _prune(directory: Path) -> None:
    """Delete the least recently used entries beyond :data:`MAX_ENTRIES` (a reader that opened one keeps it)."""
    entries = []
    for path in directory.glob("*.mjb"):
        try:
            entries.append((path.stat().st_mtime, path))
        except OSError:  # pruned by another process meanwhile
            continue
    for _, path in sorted(entries, reverse=True)[MAX_ENTRIES:]:
        path.unlink(missing_ok=True)
