"""The report as a reader's browser shows it: headless Chromium (Debian's ``chromium``,
installed by ``tools/setup_system.sh``) loads a page and reports what a reader would meet,
and prints a page as PDF.

:func:`check_page` drives the browser over its DevTools pipe (``--remote-debugging-pipe``:
JSON messages on file descriptors 3 and 4, each ended by a NUL byte): it opens the page,
waits for its load event, and returns the console errors and failed loads the browser saw,
the images that did not decode, and the in-page links (``#anchor``) and file links whose
target does not exist. :func:`print_pdf` is Chromium's own ``--print-to-pdf``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

NAMES = ("chromium", "chromium-browser", "google-chrome")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--no-default-browser-check", "--disable-extensions")

# In the page, once loaded: the images that did not decode and every link's target.
_SURVEY = """JSON.stringify({
  images: Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0))
    .map(i => i.getAttribute('src')),
  links: Array.from(document.querySelectorAll('a[href]')).map(a => a.getAttribute('href')),
  ids: Array.from(document.querySelectorAll('[id]')).map(e => e.id)
})"""


class BrowserError(RuntimeError):
    """No browser, or it did not answer in time."""


def executable() -> str | None:
    """The Chromium on PATH, or None."""
    for name in NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


@dataclass
class PageCheck:
    """What a reader meets on a page: console errors and failed loads, images that did not
    decode, links whose target does not exist (``#anchor`` or a file beside the page)."""

    page: Path
    console_errors: list[str] = field(default_factory=list)
    broken_images: list[str] = field(default_factory=list)
    broken_links: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not (self.console_errors or self.broken_images or self.broken_links)

    def problems(self) -> list[str]:
        return ([f"console: {e}" for e in self.console_errors]
                + [f"image does not load: {s}" for s in self.broken_images]
                + [f"link to nothing: {h}" for h in self.broken_links])


class _Pipe:
    """One Chromium with its DevTools pipe; ``call`` sends a command and returns its result,
    keeping the events that arrive meanwhile in ``events``."""

    def __init__(self, exe: str, profile: str) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        os.set_inheritable(to_browser_r, True)
        os.set_inheritable(from_browser_w, True)

        def fds() -> None:  # the browser reads commands on fd 3 and writes on fd 4
            import fcntl

            # first out of the way (either end may itself be fd 3 or 4), then in place
            r = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD, 10)
            w = fcntl.fcntl(from_browser_w, fcntl.F_DUPFD, 10)
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.proc = subprocess.Popen(
            [exe, *FLAGS, "--remote-debugging-pipe", f"--user-data-dir={profile}",
             "about:blank"], preexec_fn=fds, pass_fds=(3, 4),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next = 0
        self.events: list[dict] = []

    def _read(self, deadline: float) -> dict:
        import select

        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_browser], [], [], left)[0]:
                raise BrowserError("the browser did not answer in time")
            chunk = os.read(self._from_browser, 1 << 16)
            if not chunk:
                raise BrowserError("the browser closed its DevTools pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict:
        self._next += 1
        message = {"id": self._next, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == method for e in self.events):
            self.events.append(self._read(deadline))

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5.0)
        except (BrowserError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)


def _errors(events: list[dict]) -> list[str]:
    """Console errors, uncaught exceptions and error log entries (a failed load is one:
    "Failed to load resource ... URL")."""
    out = []
    for e in events:
        method, p = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append(" ".join(str(a.get("value", a.get("description", "")))
                                for a in p.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            out.append(p.get("exceptionDetails", {}).get("text", "exception"))
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            entry = p["entry"]
            out.append(f"{entry.get('text', '')} {entry.get('url', '')}".strip())
    return out


def _dead_links(page: Path, links: list[str], ids: list[str]) -> list[str]:
    """The links of ``page`` whose target is missing: ``#anchor`` without that id, or a
    relative file (beside the page) that does not exist. Web links are not followed."""
    out = []
    for href in links:
        url = urlparse(href)
        if url.scheme in ("http", "https", "mailto"):
            continue
        if not url.path:
            if url.fragment and url.fragment not in ids:
                out.append(href)
            continue
        target = Path(unquote(url.path)) if url.scheme == "file" else page.parent / unquote(url.path)
        if not target.exists():
            out.append(href)
    return out


def check_page(page: str | Path, timeout: float = 60.0) -> PageCheck:
    """Open ``page`` (an HTML file) in headless Chromium and return what a reader meets."""
    exe = executable()
    if exe is None:
        raise BrowserError("no Chromium on PATH (tools/setup_system.sh installs Debian's "
                           "chromium)")
    page = Path(page).resolve()
    with tempfile.TemporaryDirectory(prefix="pom-study-browser-") as profile:
        browser = _Pipe(exe, profile)
        try:
            target = browser.call("Target.createTarget", {"url": "about:blank"}, timeout=timeout)
            session = browser.call("Target.attachToTarget", {
                "targetId": target["targetId"], "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                browser.call(f"{domain}.enable", session=session)
            browser.call("Page.navigate", {"url": page.as_uri()}, session=session)
            browser.wait_for("Page.loadEventFired", timeout)
            survey = browser.call("Runtime.evaluate", {"expression": _SURVEY,
                                                       "returnByValue": True}, session=session)
            found = json.loads(survey["result"]["value"])
        finally:
            browser.close()
    return PageCheck(page=page, console_errors=_errors(browser.events),
                     broken_images=found["images"],
                     broken_links=_dead_links(page, found["links"], found["ids"]))


def print_pdf(page: str | Path, pdf: str | Path, timeout: float = 120.0) -> Path:
    """Print ``page`` (an HTML file) to ``pdf`` with headless Chromium; returns ``pdf``."""
    exe = executable()
    if exe is None:
        raise BrowserError("no Chromium on PATH: --pdf needs it (tools/setup_system.sh "
                           "installs Debian's chromium)")
    from study.core.cache import atomic_path

    pdf = Path(pdf)
    with tempfile.TemporaryDirectory(prefix="pom-study-browser-") as profile, \
            atomic_path(pdf) as tmp:
        try:
            subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", "--no-pdf-header-footer",
                            f"--print-to-pdf={tmp}", Path(page).resolve().as_uri()],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           timeout=timeout, check=True)
        except (subprocess.TimeoutExpired, subprocess.CalledProcessError) as exc:
            raise BrowserError(f"chromium could not print {page}: {exc}") from None
        if not Path(tmp).is_file() or Path(tmp).stat().st_size == 0:
            raise BrowserError(f"chromium printed nothing for {page}")
    return pdf
