"""Every command's output paths, checked before any work: never an input, never inside a store or a dataset that
the command does not own, never two outputs on one path, and writable.

A command lists all the paths it will write — including the ones it derives, such as ``X.json`` beside ``X.html``
— and all the paths it reads, and calls :func:`check_outputs` first; a refusal is one line naming the flag, the
path and what to do instead (:class:`~handprior.errors.InputError`, exit 1).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Literal, Sequence

from handprior.errors import InputError

Kind = Literal["file", "directory", "run_dir", "dataset"]
"""What an output is: a file; a directory the command fills (``sim check``'s PNGs, a sweep, a checkpoint); a
rollout store (``eval``: it may already be one, to resume); a LeRobot dataset (``collect``: likewise)."""


@dataclass(frozen=True)
class Output:
    flag: str
    """How the user gave it: ``--out``, or ``the .json beside --out X.html,`` for a derived path."""
    path: Path
    kind: Kind = "file"


@dataclass(frozen=True)
class Input:
    flag: str
    path: Path


def derived(flag: str, out: Path, suffix: str) -> Output:
    """The file a command writes beside ``out`` (same name, ``suffix``)."""
    return Output(f"the {suffix} beside {flag} {out},", out.with_suffix(suffix))


def check_outputs(outputs: Sequence[Output], inputs: Iterable[Input | None] = ()) -> None:
    """Refuse, naming the flag and path, an output that would overwrite an input, another output, or a rollout
    store's or a dataset's own file, or that cannot be written (a directory where a file goes, a file where a
    directory goes, no write permission)."""
    read = [(i, i.path.resolve()) for i in inputs if i is not None]
    seen: dict[Path, Output] = {}
    for output in outputs:
        where = output.path.resolve()
        if where in seen:
            raise InputError(f"{output.flag} {output.path} is also {seen[where].flag}: the second would replace "
                             "the first; give them different paths")
        seen[where] = output
        for given, path in read:
            if where == path or path in where.parents:
                what = "is" if where == path else "lies inside"
                raise InputError(f"{output.flag} {output.path} {what} the input {given.flag} {given.path}: it would "
                                 "be overwritten; write somewhere else")
        _check_container(output, where)
        _check_writable(output, where)


def _check_container(output: Output, where: Path) -> None:
    """Refuse an output inside a store or dataset (whose files only their own API writes), and an ``eval`` store
    that is a dataset or a ``collect`` dataset that is a store."""
    from handprior.data.lerobot import is_dataset_dir
    from handprior.evaluation.store import MANIFEST

    for directory in (where, *where.parents):
        own = directory == where and output.kind in ("run_dir", "dataset")
        # both marks, not either: a parent directory that merely holds an episodes/ folder is no store
        store = (directory / MANIFEST).is_file() and (directory / "episodes").is_dir()
        if store and not (own and output.kind == "run_dir"):
            raise InputError(f"{output.flag} {output.path}: {directory} is a rollout store (RUN_DIR), written only "
                             "by handprior eval; give a path outside it")
        if is_dataset_dir(directory) and not (own and output.kind == "dataset"):
            raise InputError(f"{output.flag} {output.path}: {directory} is a LeRobot dataset, written only by "
                             "handprior collect; give a path outside it")


def _check_writable(output: Output, where: Path) -> None:
    if output.kind == "file" and where.is_dir():
        raise InputError(f"{output.flag} {output.path} is a directory; give a file path, e.g. "
                         f"{output.path / output.path.with_suffix(output.path.suffix or '.out').name}")
    if output.kind != "file" and where.exists() and not where.is_dir():
        raise InputError(f"{output.flag} {output.path} is a file; give a directory")
    existing = where
    while not existing.exists():
        existing = existing.parent
    if existing != where and not existing.is_dir():
        raise InputError(f"{output.flag} {output.path}: {existing} is a file, so nothing can be created under it")
    if not os.access(existing, os.W_OK):
        raise InputError(f"{output.flag} {output.path}: {existing} is not writable")
