"""Headless Chromium for tests that open handprior's HTML report as a user would."""

from __future__ import annotations

import subprocess
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
"""Debian's chromium (``.ci/run`` installs it)."""


def chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    """Run headless Chromium with a fresh profile under ``tmp_path`` and no background networking."""
    command = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run",
               f"--user-data-dir={tmp_path / 'chromium-profile'}", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


class DevToolsPage:
    """One page of headless Chromium driven over the DevTools protocol (``--remote-debugging-pipe``: JSON
    messages separated by NUL bytes on file descriptors 3 and 4), so a test can click as a user does.

    Use as a context manager; :meth:`open` loads a URL, :meth:`click` presses the mouse over an element,
    :meth:`evaluate` reads a JavaScript expression's value.
    """

    def __init__(self, tmp_path: Path, width: int = 1400, height: int = 1000):
        import fcntl
        import os

        # The pipe ends go to descriptors 3 and 4 of the child; keep them above 4 here so dup2 really copies.
        to_browser, from_browser = os.pipe(), os.pipe()
        high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (*to_browser, *from_browser)]
        for fd in (*to_browser, *from_browser):
            os.close(fd)
        read_cmd, self._write, self._read, write_out = high

        def child_setup() -> None:
            os.dup2(read_cmd, 3)
            os.dup2(write_out, 4)

        command = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync", "--no-first-run", "--remote-debugging-pipe",
                   "--autoplay-policy=no-user-gesture-required", f"--window-size={width},{height}",
                   f"--user-data-dir={tmp_path / 'chromium-devtools-profile'}", "about:blank"]
        self._process = subprocess.Popen(command, preexec_fn=child_setup, close_fds=False,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(read_cmd)
        os.close(write_out)
        self._buffer = b""
        self._next_id = 0
        self._events: list[dict] = []
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self._session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                                  session=False)["sessionId"]
        self.call("Page.enable")

    def __enter__(self) -> DevToolsPage:
        return self

    def __exit__(self, *exc) -> None:
        import os

        self._process.kill()
        self._process.wait(timeout=30)
        os.close(self._write)
        os.close(self._read)

    def _receive(self, timeout_s: float) -> dict:
        import json
        import os
        import select
        import time

        deadline = time.monotonic() + timeout_s
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([self._read], [], [], remaining)[0]:
                raise TimeoutError("Chromium sent nothing in time")
            chunk = os.read(self._read, 1 << 16)
            if not chunk:
                raise RuntimeError("Chromium closed the DevTools pipe")
            self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: bool = True, timeout_s: float = 60) -> dict:
        """Send one command and return its result (events that arrive meanwhile are kept)."""
        import json
        import os

        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self._session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._receive(timeout_s)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._events.append(reply)

    def open(self, url: str, timeout_s: float = 60) -> None:
        """Navigate and wait for the load event."""
        self._events.clear()
        self.call("Page.navigate", {"url": url})
        while not any(e.get("method") == "Page.loadEventFired" for e in self._events):
            self._events.append(self._receive(timeout_s))

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 10) -> bool:
        """Evaluate until the expression is truthy or the time is up: what a click sets off through an event the
        page handles later (a navigation's ``hashchange``) is not there when the click returns."""
        import time

        deadline = time.monotonic() + timeout_s
        while not (value := self.evaluate(expression)) and time.monotonic() < deadline:
            time.sleep(0.05)
        return bool(value)

    def click(self, selector: str) -> None:
        """Scroll the element into view and click the middle of it with the mouse."""
        import json

        box = self.evaluate(f"(function () {{ var e = document.querySelector({json.dumps(selector)});"
                            "e.scrollIntoView({block: 'center'}); var r = e.getBoundingClientRect();"
                            "return [r.left + r.width / 2, r.top + r.height / 2]; })()")
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", {"type": kind, "x": box[0], "y": box[1], "button": "left",
                                                   "clickCount": 1})
