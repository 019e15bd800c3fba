"""Debian's chromium, headless, driven over the Chrome DevTools Protocol (CDP) with the
`websockets` sync client: open a page, wait for its load event, and report what went wrong on
it (console errors, uncaught exceptions, failed or >= 400 requests, images that did not load).

No browser-automation package: CDP is JSON messages over one WebSocket, and the few commands the
docs check needs fit in this module (test_docs_site.py uses it)."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.request import urlopen

from websockets.sync.client import connect

# Seconds: chromium's start (it prints its DevTools address within ~1 s here), and one page's
# load (a docs page over loopback loads in well under a second; this bounds a hung one).
START_TIMEOUT = 20.0
LOAD_TIMEOUT = 15.0
# Seconds to keep listening after the load event, for what runs just after it (Material's
# scripts, a deferred fetch) to report its errors too.
SETTLE = 0.2
# Tries at removing the browser's profile folder, 0.1 s apart (see close()).
PROFILE_REMOVAL_TRIES = 30
# The page's viewport, in CSS pixels at scale 1 (so the screenshot is this size): a laptop's.
VIEWPORT = (1280, 900)

# The images of the page that did not load (broken, or still pending at load).
BROKEN_IMAGES_JS = ("[...document.images].filter(i => !i.complete || i.naturalWidth === 0)"
                    ".map(i => i.src)")

APT_HINT = "install Debian's chromium: `sudo apt-get install chromium` (scripts/setup does)"


class ChromiumMissing(RuntimeError):
    """No chromium on PATH."""


@dataclass
class PageReport:
    """What went wrong while one page loaded: each item a line naming the problem."""

    url: str
    problems: list[str] = field(default_factory=list)


def chromium_executable() -> str:
    found = shutil.which("chromium")
    if not found:
        raise ChromiumMissing(f"no chromium on PATH: {APT_HINT}")
    return found


class Chromium:
    """One headless chromium with one page target, closed (process and profile) on exit."""

    def __init__(self) -> None:
        self._profile = Path(tempfile.mkdtemp(prefix="handsculpt-chromium-"))
        self._stack = contextlib.ExitStack()
        self._proc = subprocess.Popen(
            [chromium_executable(), "--headless=new", "--remote-debugging-port=0",
             f"--user-data-dir={self._profile}", "--no-sandbox", "--no-first-run",
             "--no-default-browser-check", "--disable-gpu",
             "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            # Its own process group: close() ends chromium's helper processes with it.
            start_new_session=True)
        try:
            browser_ws = self._devtools_address()
            port = re.search(r"ws://[^/]+:(\d+)/", browser_ws).group(1)
            # Entered as a context manager (websockets 17.1 deprecates a bare connect()); left
            # by close().
            self._ws = self._stack.enter_context(
                connect(self._page_ws(port), max_size=64 * 2**20, open_timeout=10))
            self._next_id = 0
            self._events: list[dict] = []
            for domain in ("Page", "Runtime", "Log", "Network"):
                self.call(f"{domain}.enable")
            width, height = VIEWPORT
            self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                      deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    def _devtools_address(self) -> str:
        """The browser's WebSocket address, from the line chromium prints on stderr."""
        deadline = time.monotonic() + START_TIMEOUT
        seen = []
        while time.monotonic() < deadline:
            line = self._proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            match = re.search(r"DevTools listening on (ws://\S+)", line)
            if match:
                return match.group(1)
        raise RuntimeError("chromium printed no DevTools address:\n" + "".join(seen[-20:]))

    @staticmethod
    def _page_ws(port: str) -> str:
        """The WebSocket of the page chromium opened (about:blank), from /json/list."""
        with urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as resp:
            targets = json.load(resp)
        return next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")

    def close(self) -> None:
        self._stack.close()
        self._signal_group(signal.SIGTERM)
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._signal_group(signal.SIGKILL)
            self._proc.wait()
        self._proc.stderr.close()
        # A helper process may still be writing into the profile for a moment after the browser
        # has exited: the removal is retried while the folder changes under it.
        for _ in range(PROFILE_REMOVAL_TRIES - 1):
            try:
                shutil.rmtree(self._profile)
                return
            except OSError:
                time.sleep(0.1)
        shutil.rmtree(self._profile)

    def _signal_group(self, sig: int) -> None:
        """Sends `sig` to chromium's process group (the browser and its helpers)."""
        try:
            os.killpg(self._proc.pid, sig)
        except ProcessLookupError:
            pass

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _receive(self, timeout: float) -> dict | None:
        try:
            return json.loads(self._ws.recv(timeout=timeout))
        except TimeoutError:
            return None

    def call(self, method: str, timeout: float = LOAD_TIMEOUT, **params) -> dict:
        """Sends one command and returns its result; events that arrive meanwhile are kept."""
        self._next_id += 1
        me = self._next_id
        self._ws.send(json.dumps({"id": me, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            message = self._receive(left)
            if message is None:
                break
            if message.get("id") == me:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self._events.append(message)
        raise TimeoutError(f"{method}: no answer in {timeout} s")

    def _wait_for(self, event: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(e["method"] == event for e in self._events):
            left = deadline - time.monotonic()
            message = self._receive(left) if left > 0 else None
            if message is None:
                raise TimeoutError(f"no {event} in {timeout} s")
            if "method" in message:
                self._events.append(message)

    def _drain(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            message = self._receive(left)
            if message is None:
                return
            if "method" in message:
                self._events.append(message)

    def check_page(self, url: str) -> PageReport:
        """Navigates to `url`, waits for its load event (and SETTLE more), and lists what went
        wrong on it."""
        self._events.clear()
        result = self.call("Page.navigate", url=url)
        report = PageReport(url)
        if result.get("errorText"):
            report.problems.append(f"navigation failed: {result['errorText']}")
            return report
        self._wait_for("Page.loadEventFired", LOAD_TIMEOUT)
        self._drain(SETTLE)
        broken = self.call("Runtime.evaluate", expression=BROKEN_IMAGES_JS, returnByValue=True)
        report.problems += [f"image did not load: {src}"
                            for src in broken["result"].get("value", [])]
        report.problems += _problems_in(self._events)
        return report

    def screenshot(self, path: Path) -> None:
        """The current page as a PNG at `path`."""
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))


def _problems_in(events: list[dict]) -> list[str]:
    """The errors among one page's CDP events, one line each."""
    problems = []
    urls = {}  # requestId -> URL, for the failures that name only the request
    for event in events:
        method, params = event["method"], event.get("params", {})
        if method == "Network.requestWillBeSent":
            urls[params["requestId"]] = params["request"]["url"]
        elif method == "Network.responseReceived":
            status = params["response"]["status"]
            if status >= 400:
                problems.append(f"HTTP {status}: {params['response']['url']}")
        elif method == "Network.loadingFailed" and not params.get("canceled"):
            url = urls.get(params["requestId"], params["requestId"])
            problems.append(f"request failed ({params.get('errorText')}): {url}")
        elif method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])
            problems.append(f"console.{params['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            problems.append(f"uncaught exception: {text}")
        elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
            entry = params["entry"]
            problems.append(f"log error ({entry['source']}): {entry['text']}"
                            + (f" {entry['url']}" if entry.get("url") else ""))
    return problems
