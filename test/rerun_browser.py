"""Render a Rerun recording in Rerun's web viewer in headless Chromium; take screenshots.

Test helper (no test here).  ``rerun --serve-web`` hosts the viewer (HTTP) and
the recording (gRPC) on local ports; Chromium (Debian package ``chromium``,
software WebGL through SwiftShader) is driven over the DevTools protocol on a
pipe (``--remote-debugging-pipe``: fd 3 for commands, fd 4 for replies, each
message JSON terminated by a NUL byte), so no websocket library is needed.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout_s} s")


class RerunWebServer:
    """``rerun --serve-web FILE.rrd`` on free local ports; ``url`` opens the recording."""

    def __init__(self, rrd: str | Path, log: str | Path):
        rerun = Path(sys.executable).with_name("rerun")
        self.web_port, self.grpc_port = free_port(), free_port()
        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            [str(rerun), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(self.web_port),
             "--port", str(self.grpc_port), str(rrd)],
            stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            # the venv's ``rerun`` is a Python wrapper that starts the viewer binary as its
            # child: terminating the wrapper alone left the binary serving (and spinning at
            # 40-70 % of a core) after every test run, so the whole group is signalled
            start_new_session=True)
        try:
            _wait_port(self.web_port, 30)
            _wait_port(self.grpc_port, 30)
        except TimeoutError:
            self.close()
            raise
        proxy = quote(f"rerun+http://localhost:{self.grpc_port}/proxy", safe="")
        self.url = f"http://127.0.0.1:{self.web_port}?url={proxy}"

    def close(self) -> None:
        """Stop the wrapper and the viewer binary it started (one process group)."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break                       # the whole group is gone
            try:
                self.proc.wait(5)
                os.killpg(self.proc.pid, 0)  # wrapper gone; is the binary still there?
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                break
            time.sleep(0.5)
        self._log.close()


class Chromium:
    """Headless Chromium with the DevTools protocol on a pipe."""

    def __init__(self, executable: str, *, width: int = 1600, height: int = 1000, log: str | Path):
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def wire():  # in the child: fd 3 = commands in, fd 4 = replies out
            os.dup2(to_child_r, 3)
            os.dup2(from_child_w, 4)

        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            [executable, "--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-gl=angle",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--window-size={width},{height}",
             "--hide-scrollbars", "--no-first-run", "--no-default-browser-check", "--mute-audio",
             f"--user-data-dir={Path(log).with_suffix('.profile')}",
             "--remote-debugging-pipe", "about:blank"],
            stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            preexec_fn=wire, close_fds=False)
        os.close(to_child_r)
        os.close(from_child_w)
        self._next_id = 0
        self._buffer = b""
        self.width, self.height = width, height
        self.session: str | None = None

    # ------------------------------------------------------------------ protocol
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        return self._next_id

    def _read(self, timeout_s: float) -> dict:
        import select
        deadline = time.monotonic() + timeout_s
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                raise TimeoutError("no reply from Chromium")
            ready, _, _ = select.select([self._from_child], [], [], left)
            if ready:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise TimeoutError("Chromium closed the DevTools pipe")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, *, session: str | None = None,
             timeout_s: float = 30.0) -> dict:
        """Send a command and wait for its reply (events in between are dropped)."""
        mid = self._send(method, params, session)
        while True:
            msg = self._read(timeout_s)
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    # ------------------------------------------------------------------ page
    def open(self, url: str) -> None:
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False},
                  session=self.session)
        self.call("Page.enable", session=self.session)
        self.call("Page.navigate", {"url": url}, session=self.session)

    def _reattach(self) -> None:
        """Attach to the page again (a renderer swap or crash detaches the session)."""
        pages = [t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page"]
        if not pages:
            raise RuntimeError("Chromium has no page any more")
        self.session = self.call("Target.attachToTarget",
                                 {"targetId": pages[-1]["targetId"], "flatten": True})["sessionId"]

    def screenshot(self, path: str | Path) -> Path:
        try:
            data = self.call("Page.captureScreenshot", {"format": "png"}, session=self.session,
                             timeout_s=60)["data"]
        except RuntimeError as exc:
            if "Not attached" not in str(exc) and "No target" not in str(exc):
                raise
            self._reattach()
            data = self.call("Page.captureScreenshot", {"format": "png"}, session=self.session,
                             timeout_s=60)["data"]
        p = Path(path)
        p.write_bytes(base64.b64decode(data))
        return p

    def close(self) -> None:
        try:
            self._send("Browser.close")
        except OSError:
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        self._log.close()


def render_until(chromium: str, rrd: Path, shot: Path, measure, done, tmp: Path,
                 timeout_s: float = 75.0) -> tuple[dict, Path | None]:
    """Serve ``rrd`` to Rerun's web viewer in Chromium and screenshot it every 3 s into
    ``shot`` until ``done(checks)``, ``checks = measure(image)`` (an RGB int array; None
    while what it looks for has not appeared), or the timeout; (last checks, screenshot)."""
    import time

    import numpy as np
    from PIL import Image

    server = RerunWebServer(rrd, tmp / "rerun_serve.log")
    browser = Chromium(chromium, width=1600, height=1000, log=tmp / "chromium.log")
    checks: dict = {}
    path = None
    try:
        browser.open(server.url)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            time.sleep(3.0)
            path = browser.screenshot(shot)
            found = measure(np.asarray(Image.open(path).convert("RGB")).astype(int))
            if found is None:
                continue
            checks = found
            if done(checks):
                break
    finally:
        browser.close()
        server.close()
    return checks, path
