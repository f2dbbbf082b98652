"""The length T of the initial decision window, given in control steps (``120``) or seconds (``2.0s``).

The paper computes HandPriorScore over W_T with T = 120 steps of its robot's control loop (:data:`handprior.PAPER_WINDOW`).
What matters is that the window covers the *initial*
hand preference — the motion before either hand reaches the apple — so a window is better stated in seconds and
converted with the rate of the episodes it scores. The built-in simulator runs at 20 Hz, where 120 steps (6 s)
reach past the scripted expert's grasp, so the default (``MetricParams.DEFAULT_WINDOW``, the one home of the
window every consumer uses: metrics, report, sweep, risk, the rollout video's overlay) is shorter: it ends before
the expert's median first contact with the apple (measured by ``benchmarks/expert_first_contact.py``; the
numbers and the choice are in ``docs/metrics.md``). ``--window 120`` is the paper's T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from handprior.errors import HandpriorError

SECONDS_SUFFIX = "s"


class WindowError(HandpriorError, ValueError):
    """A window that cannot be parsed or converted; the message says what was given and what is expected."""


@dataclass(frozen=True)
class WindowLength:
    """A window length as given: ``steps`` control steps, or ``seconds`` (exactly one is set)."""

    steps: int | None = None
    seconds: float | None = None

    def __str__(self) -> str:
        return f"{self.steps}" if self.steps is not None else f"{self.seconds:g}s"

    def in_steps(self, control_hz: float | None) -> int:
        """T in control steps; a length in seconds needs the episodes' control rate (Hz)."""
        if self.steps is not None:
            return self.steps
        if not control_hz:
            raise WindowError(
                f"window {self}: the sources do not share one control rate, so a window in seconds cannot be "
                "converted; give it in control steps (e.g. --window 120)"
            )
        steps = round(self.seconds * control_hz)
        if steps < 1:
            raise WindowError(f"window {self} is shorter than one control step at {control_hz:g} Hz")
        return steps


def parse_window(text: str | int) -> WindowLength:
    """``"120"`` → 120 steps; ``"2.0s"`` → 2 seconds. Anything else raises :class:`WindowError`."""
    raw = str(text).strip()
    try:
        if raw.lower().endswith(SECONDS_SUFFIX):
            seconds = float(raw[: -len(SECONDS_SUFFIX)])
            if not math.isfinite(seconds) or seconds <= 0:
                raise ValueError
            return WindowLength(seconds=seconds)
        steps = int(raw)
        if steps < 1:
            raise ValueError
        return WindowLength(steps=steps)
    except ValueError:
        raise WindowError(
            f"window {raw!r}: expected a positive number of control steps (120) or seconds (2.0s)"
        ) from None
