"""How the demo runs its steps: each step is an ordinary ``handprior`` command, checked against the CLI before it
runs, shown in ``DEMO_DIR/commands.sh`` exactly as it runs, run as a subprocess (or several side by side), and
marked done in ``DEMO_DIR/.steps/`` so that a re-run resumes where it stopped.

:func:`check_args` is the edge between the demo and the CLI: every ``--flag`` of a step must be an option of the
command it names, so a renamed flag fails at once (and in ``tests/test_demo.py``, which checks every flag the
demo's source spells), not after the steps before it have run.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

from handprior import fileio
from handprior.errors import HandpriorError

SIDE_BY_SIDE_POLL_S = 1.0
"""How often the demo looks whether a step running side by side has ended, seconds."""
SIDE_BY_SIDE_STATUS_S = 60.0
"""How often it prints the last progress line of each step running side by side, seconds."""


class DemoStepFailed(HandpriorError, RuntimeError):
    """A step's command exited non-zero; its own message was printed above (for a step run side by side, the end
    of its log is in this error's message)."""


@lru_cache(maxsize=1)
def _cli():
    import typer

    from handprior.cli import _register, app

    _register()
    return typer.main.get_command(app)


def command_options(words: Sequence[str]) -> tuple[tuple[str, ...], set[str]]:
    """The command path that ``words`` (a step's arguments) start with and that command's option names."""
    command, path = _cli(), []
    for word in words:
        sub = getattr(command, "commands", {}).get(str(word))
        if sub is None:
            break
        command, path = sub, [*path, str(word)]
    if hasattr(command, "commands") and "--help" not in words:  # a group runs only to show its help
        raise ValueError(f"handprior {' '.join(map(str, words[:2]))}: no such command")
    names = {"--help", *(opt for param in command.params for opt in (*param.opts, *param.secondary_opts))}
    return tuple(path), names


def check_args(args: Sequence[str]) -> None:
    """``ValueError`` naming the step's flags that its command does not have (e.g. after a rename)."""
    path, names = command_options(args)
    unknown = [str(a) for a in args[len(path):] if str(a).startswith("--") and str(a).split("=")[0] not in names]
    if unknown:
        raise ValueError(f"handprior {' '.join(path)} has no option {', '.join(unknown)}")


@dataclass
class StepRunner:
    """Runs the demo's steps in ``out``; ``log`` gets one line per event."""

    out: Path
    log: Callable[[str], None] = print

    def step(self, name: str, args: Sequence[str]) -> None:
        """Run ``handprior ARGS`` unless step ``name`` already finished; record the command."""
        begun = self.begin(name, args)
        if begun is None:
            return
        command, shown = begun
        self.log(f"[run]  {name}: {shown}")
        started = time.perf_counter()
        result = subprocess.run(command)
        if result.returncode != 0:
            raise DemoStepFailed(f"step {name!r} failed (exit {result.returncode}): {shown}")
        self.finish(name, shown, started)

    def side_by_side(self, steps: Sequence[tuple[str, Sequence[str]]], lanes: int) -> None:
        """Run independent steps ``(name, args)`` in order, ``lanes`` at a time (at least two).

        Side by side, each step's output goes to ``DEMO_DIR/logs/NAME.log`` (two progress displays would garble
        the terminal); the demo prints when each starts and ends, and every minute the last progress line of
        each. A failed step starts no further one; the running ones finish, then the demo stops with the failed
        step's command and the end of its log."""
        waiting = list(steps)
        running: dict[str, tuple[subprocess.Popen, str, float, Path]] = {}
        failed: list[str] = []
        last_status = time.perf_counter()
        while waiting or running:
            while waiting and len(running) < lanes and not failed:
                name, args = waiting.pop(0)
                begun = self.begin(name, args)
                if begun is None:
                    continue
                command, shown = begun
                log = self.out / "logs" / f"{name}.log"
                log.parent.mkdir(parents=True, exist_ok=True)
                self.log(f"[run]  {name} (side by side; output in {log}): {shown}")
                with open(log, "wb") as sink:
                    process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT)
                running[name] = (process, shown, time.perf_counter(), log)
            if not running:
                break
            time.sleep(SIDE_BY_SIDE_POLL_S)
            for name, (process, shown, started, log) in list(running.items()):
                code = process.poll()
                if code is None:
                    continue
                del running[name]
                if code == 0:
                    self.finish(name, shown, started)
                    self.log(f"[done] {name} in {time.perf_counter() - started:.0f} s; it ended with:\n"
                             f"{last_lines(log, 2)}")
                else:
                    failed.append(f"step {name!r} failed (exit {code}): {shown}\nend of {log}:\n{last_lines(log, 15)}")
            if running and time.perf_counter() - last_status >= SIDE_BY_SIDE_STATUS_S:
                last_status = time.perf_counter()
                self.log("       " + "; ".join(f"{name}: {last_lines(log, 1, 'step ') or 'starting'}"
                                               for name, (_, _, _, log) in running.items()))
        if failed:
            raise DemoStepFailed("\n".join(failed))

    def begin(self, name: str, args: Sequence[str]) -> tuple[list[str], str] | None:
        """Step ``name``'s command and how it is shown, appended to ``commands.sh``; ``None`` (and a ``[done]``
        line) when its marker says it finished."""
        if self.marker(name).exists():
            self.log(f"[done] {name}")
            return None
        try:
            check_args(args)
        except ValueError as exc:
            raise DemoStepFailed(f"step {name!r}: {exc}") from None
        shown = "handprior " + " ".join(shlex.quote(str(a)) for a in args)
        fileio.append_line(self.out / "commands.sh", shown)
        return [sys.executable, "-m", "handprior", *map(str, args)], shown

    def finish(self, name: str, shown: str, started: float) -> None:
        fileio.write_json(self.marker(name), {"seconds": time.perf_counter() - started, "command": shown}, indent=None)

    def marker(self, name: str) -> Path:
        return self.out / ".steps" / f"{name}.done"



def last_lines(log: Path, n: int, containing: str | None = None) -> str:
    """The last ``n`` non-empty lines of ``log`` (of those containing ``containing``, if given), joined."""
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return ""
    if containing is not None:
        lines = [line for line in lines if containing in line]
    return "\n".join(lines[-n:])
