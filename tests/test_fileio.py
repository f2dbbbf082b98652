"""handprior.fileio: all-or-nothing writes, appends, and the directory lock across processes."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from handprior import fileio


def _leftovers(directory):
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(fileio.PARTIAL_SUFFIX))


def test_a_write_replaces_the_whole_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "doc.json"
    fileio.write_json(path, {"a": 1})
    assert path.read_text() == '{\n  "a": 1\n}\n'
    fileio.write_text(path, "second")
    assert path.read_text() == "second"
    assert _leftovers(path.parent) == []


def test_a_failing_write_keeps_the_old_content(tmp_path):
    path = tmp_path / "doc.txt"
    fileio.write_text(path, "old")

    def half_then_fail(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        fileio.atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert _leftovers(tmp_path) == []
    with pytest.raises(RuntimeError), fileio.atomic_path(path) as tmp:
        tmp.write_text("written by a library")
        raise RuntimeError("encoder crashed")
    assert path.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_temporary_names_are_hidden_and_unique(tmp_path):
    names = {fileio.temporary_path(tmp_path / "x.parquet").name for _ in range(50)}
    assert len(names) == 50
    assert all(n.startswith(".x.parquet.") and n.endswith(fileio.PARTIAL_SUFFIX) for n in names)


def test_append_line_adds_complete_lines(tmp_path):
    path = tmp_path / "log.jsonl"
    for i in range(3):
        fileio.append_line(path, json.dumps({"i": i}))
    assert [json.loads(line) for line in path.read_text().splitlines()] == [{"i": 0}, {"i": 1}, {"i": 2}]


HOLD = (
    "import sys\nfrom handprior.fileio import DirectoryLock\n"
    "DirectoryLock(sys.argv[1]).acquire()\nprint('held', flush=True)\nsys.stdin.read()\n"
)
"""Holds the lock until the test kills it (its stdin never closes before): no clock decides how long."""


def test_the_lock_excludes_a_second_process_and_dies_with_its_holder(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(fileio.LockHeldError, match=f"pid {holder.pid} on {socket.gethostname()}"):
            fileio.DirectoryLock(tmp_path).acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.communicate()  # waits, and closes its pipes
    assert (tmp_path / fileio.LOCK_FILE).exists(), "a killed holder leaves its lock file"
    lock = fileio.DirectoryLock(tmp_path)
    with lock:
        assert lock.held
        assert fileio.read_lock_holder(tmp_path / fileio.LOCK_FILE)["pid"] == os.getpid()
    assert not lock.held
    assert not (tmp_path / fileio.LOCK_FILE).exists()


def test_one_process_cannot_take_its_own_directory_twice(tmp_path):
    with fileio.DirectoryLock(tmp_path):
        with pytest.raises(fileio.LockHeldError):
            fileio.DirectoryLock(tmp_path).acquire()
