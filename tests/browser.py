"""A headless Chromium driven over the Chrome DevTools protocol on a pipe (``--remote-debugging-pipe``:
the browser reads commands on fd 3 and writes replies and events on fd 4, NUL-terminated JSON), with
nothing but the standard library: no driver binary, no browser build of a test framework.

:func:`render` opens one page (a ``file://`` URL), waits for its load event and its images, and
returns what it did (:class:`Rendered`): every request the page made, every console message and
uncaught exception, each ``<img>``'s natural size, and a PNG screenshot of the whole page.

Chromium is Debian's ``chromium`` (``/usr/bin/chromium``, or ``$DCMAP_CHROMIUM``); when it is missing
:func:`chromium` raises (the browser tests fail, they never skip). As root it runs with
``--no-sandbox``; background networking, component updates, sync and QUIC are off, and every run
has a fresh profile, so that any request seen is one the page made.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--disable-extensions",
    "--remote-debugging-pipe",
)
WIDTH, HEIGHT = 1280, 900
TIMEOUT_S = 60.0


def chromium() -> str:
    """The Chromium executable: ``$DCMAP_CHROMIUM``, else ``chromium`` on the PATH; an error when
    neither exists (install it: ``apt-get install -y chromium``)."""
    exe = os.environ.get("DCMAP_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe or not Path(exe).exists():
        raise RuntimeError("chromium not found: apt-get install -y chromium (the browser tests need it)")
    return exe


@dataclass
class Rendered:
    """What one page did in the browser: requests (URLs), console messages and exceptions
    ((level, text)), failed loads, the images' (src prefix, natural width, natural height), and a
    PNG screenshot of the full page."""

    requests: list[str] = field(default_factory=list)
    console: list[tuple[str, str]] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    images: list[tuple[str, int, int]] = field(default_factory=list)
    screenshot: bytes = b""

    @property
    def errors(self) -> list[tuple[str, str]]:
        """The console messages of level error (and uncaught exceptions)."""
        return [(lv, t) for lv, t in self.console if lv in ("error", "exception", "assert")]

    @property
    def network(self) -> list[str]:
        """The requests that left the machine's files: any URL other than ``file:``, ``data:``,
        ``blob:`` or ``about:``."""
        return [u for u in self.requests if not u.startswith(("file:", "data:", "blob:", "about:"))]


class Browser:
    """One Chromium process and its DevTools pipe (use as a context manager); :meth:`render`
    opens each page in a new tab of its own."""

    def __init__(self) -> None:
        self.profile = tempfile.mkdtemp(prefix="dcmap-chromium-")
        to_browser_r, self._w = os.pipe()
        self._r, from_browser_w = os.pipe()
        # the child's fd 3 reads the commands, fd 4 writes the replies (moved above 10 first, so
        # that the two dup2 calls in the child cannot overwrite each other)
        cr, cw = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_browser_w, fcntl.F_DUPFD, 10)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self.proc = subprocess.Popen(
            [chromium(), *FLAGS, f"--user-data-dir={self.profile}", f"--window-size={WIDTH},{HEIGHT}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(3, 4),
            preexec_fn=lambda: (os.dup2(cr, 3), os.dup2(cw, 4)) and None,
        )
        os.close(cr)
        os.close(cw)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=10)
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("chromium: no reply on the DevTools pipe in time")
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium exited (code {self.proc.poll()})")
                self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 30) -> dict:
        """Send one command and wait for its reply (events that arrive meanwhile are kept)."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            m = self._read(deadline)
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def render(self, url: str, timeout: float = TIMEOUT_S) -> Rendered:
        """Open ``url`` in a new tab, wait for its load event and its images, take a screenshot of
        the whole page, close the tab; see :class:`Rendered`."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        s = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable", session=s)
        metrics = {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False}
        self.send("Emulation.setDeviceMetricsOverride", metrics, session=s)
        self.events.clear()
        self.send("Page.navigate", {"url": url}, session=s)
        self.wait_event("Page.loadEventFired", s, timeout)
        got = self.send("Runtime.evaluate", {"expression": IMAGES_JS, "awaitPromise": True}, session=s, timeout=timeout)
        images = [(str(x[0]), int(x[1]), int(x[2])) for x in json.loads(got["result"]["value"])]
        size = self.send("Page.getLayoutMetrics", session=s)["cssContentSize"]
        clip = {"x": 0, "y": 0, "width": size["width"], "height": min(size["height"], 16384), "scale": 1}
        shot = self.send("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True, "clip": clip}, s)
        self.send("Runtime.evaluate", {"expression": "1"}, session=s)  # events up to here are in self.events
        out = Rendered(images=images, screenshot=base64.b64decode(shot["data"]))
        for e in self.events:
            if e.get("sessionId") == s:
                _note(out, e)
        self.events.clear()
        self.send("Target.closeTarget", {"targetId": target})
        return out

    def wait_event(self, method: str, session: str, timeout: float = TIMEOUT_S) -> dict:
        """Wait for the event ``method`` of ``session`` (or return one already received)."""
        for i, e in enumerate(self.events):
            if e.get("method") == method and e.get("sessionId") == session:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout
        while True:
            m = self._read(deadline)
            if m.get("method") == method and m.get("sessionId") == session:
                return m
            self.events.append(m)


IMAGES_JS = """
Promise.all(Array.from(document.images).map(i => i.decode().catch(() => null))).then(() =>
  JSON.stringify(Array.from(document.images).map(i => [i.src.slice(0, 40), i.naturalWidth, i.naturalHeight])))
"""


def render(url: str, timeout: float = TIMEOUT_S) -> Rendered:
    """Open ``url`` in a fresh headless Chromium; see :class:`Rendered`."""
    with Browser() as b:
        return b.render(url, timeout)


def _note(out: Rendered, e: dict) -> None:
    m, p = e.get("method"), e.get("params", {})
    if m == "Network.requestWillBeSent":
        out.requests.append(p["request"]["url"])
    elif m == "Network.loadingFailed":
        out.failed.append(f"{p.get('errorText')} ({p.get('requestId')})")
    elif m == "Runtime.consoleAPICalled":
        text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
        out.console.append((p.get("type", ""), text))
    elif m == "Runtime.exceptionThrown":
        d = p.get("exceptionDetails", {})
        out.console.append(("exception", str(d.get("exception", {}).get("description") or d.get("text"))))
    elif m == "Log.entryAdded":
        entry = p.get("entry", {})
        out.console.append((entry.get("level", ""), f"{entry.get('text')} {entry.get('url', '')}".strip()))


def png_size(data: bytes) -> tuple[int, int]:
    """(width, height) of a PNG from its IHDR chunk."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
