"""A screenshot of a Rerun recording (.rrd) in Rerun's own web viewer, rendered by headless Chromium.

    python scripts/view_rrd.py out/side.rrd --png out/side.png
    python scripts/view_rrd.py out/side.rrd --png out/side.png --wait 30 --width 1600 --height 900 --port 9190

It starts ``rerun FILE --serve-web`` (the web viewer over HTTP on ``--port``, the recording over
gRPC on a free port), opens ``http://127.0.0.1:PORT/?url=rerun+http://127.0.0.1:GRPC/proxy&renderer=webgl``
in ``chromium --headless=new`` (WebGL through ANGLE on SwiftShader, Chromium's software
rasteriser, since a headless machine has no GPU), waits ``--wait`` seconds for the viewer to load
and draw the recording, takes a screenshot over the DevTools protocol (``Page.captureScreenshot``)
and stops both processes (also on an error, Ctrl-C or SIGTERM). The page is ``--width`` x
``--height`` CSS pixels at device scale 1, so the PNG has that many pixels. The capture itself
waits for the viewer's next frame, which under SwiftShader on 2 busy cores takes another 5-20 s;
the viewer plays the recording once and stops at its end, so a wait longer than the recording
shows its last frame. ``--verbose`` prints the page's console warnings and errors and the time of
each step; ``--keep-logs DIR`` keeps rerun's and chromium's output.

Needs the ``rerun`` CLI (rerun-sdk), Chromium (``apt-get install chromium``; or ``--chromium
PATH``) and websocket-client (``pip install -e .[view]``). A tool, not part of the package or CI.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--hide-scrollbars",
    "--mute-audio",
    "--remote-allow-origins=*",
    # WebGL with no GPU: ANGLE on SwiftShader (software Vulkan)
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
)


class ViewError(RuntimeError):
    """A failure reported in one line (no traceback), exit status 1."""

    status = 1


class UsageError(ViewError):
    """A mistake in the command line (a missing file or program), exit status 2."""

    status = 2


def free_port(port: int = 0) -> int:
    """``port`` if it is free on 127.0.0.1 (else a UsageError), or a free one for ``port = 0``."""
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            raise UsageError(f"--port {port}: already in use")
        return s.getsockname()[1]


def last_line(log_path: Path) -> str:
    lines = [ln for ln in log_path.read_text(errors="replace").splitlines() if ln.strip()]
    return lines[-1].strip()[:300] if lines else "(no output)"


def find_chromium(explicit: str | None) -> str:
    if explicit:
        if shutil.which(explicit) is None:
            raise UsageError(f"--chromium {explicit}: not found or not executable")
        return shutil.which(explicit)
    for name in CHROMIUM_NAMES:
        if path := shutil.which(name):
            return path
    raise UsageError(
        "no Chromium found (tried " + ", ".join(CHROMIUM_NAMES) + "): apt-get install chromium, or give --chromium PATH"
    )


def start(cmd: list[str], log) -> subprocess.Popen:
    """Start ``cmd`` in its own process group (so it and its children can be stopped together)."""
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)


def stop(proc: subprocess.Popen | None, grace_s: float = 5.0) -> None:
    """SIGTERM the process group of ``proc``, SIGKILL it after ``grace_s`` seconds."""
    if proc is None or proc.poll() is not None:
        return
    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


def wait_http(url: str, proc: subprocess.Popen, what: str, log_path: Path, timeout_s: float = 30.0) -> bytes:
    """GET ``url`` until it answers (``proc`` must stay alive meanwhile); returns the body."""
    t_end = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            raise ViewError(f"{what} exited with status {proc.returncode}: {last_line(log_path)}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read()
        except OSError:
            if time.monotonic() > t_end:
                raise ViewError(f"{what} did not answer at {url} within {timeout_s:.0f} s (log: {log_path})")
            time.sleep(0.25)


class DevTools:
    """A minimal Chrome DevTools protocol client over one page's websocket."""

    def __init__(self, ws_url: str, verbose: bool = False):
        import websocket

        self.ws = websocket.create_connection(ws_url, timeout=60, suppress_origin=True)
        self.next_id, self.verbose = 0, verbose

    def call(self, method: str, timeout_s: float = 60.0, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps(dict(id=self.next_id, method=method, params=params)))
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise ViewError(f"DevTools {method}: {msg['error'].get('message', msg['error'])}")
                return msg.get("result", {})
            self.event(msg)
        raise ViewError(f"DevTools {method}: no answer within {timeout_s:.0f} s")

    def pump(self, seconds: float) -> None:
        """Read (and, with ``verbose``, print) events for ``seconds``."""
        t_end = time.monotonic() + seconds
        while (left := t_end - time.monotonic()) > 0:
            self.ws.settimeout(min(left, 1.0))
            try:
                self.event(json.loads(self.ws.recv()))
            except Exception as e:  # websocket timeout: nothing arrived in this second
                if type(e).__name__ != "WebSocketTimeoutException":
                    raise
        self.ws.settimeout(60)

    def event(self, msg: dict) -> None:
        if not self.verbose:
            return
        if msg.get("method") == "Runtime.consoleAPICalled":
            if msg["params"]["type"] in ("debug", "trace"):  # the viewer's wgpu/naga chatter
                return
            args = " ".join(str(a.get("value", a.get("description", ""))) for a in msg["params"]["args"])
            print(f"  console.{msg['params']['type']}: {args[:300]}", file=sys.stderr)
        elif msg.get("method") == "Runtime.exceptionThrown":
            print(f"  exception: {msg['params']['exceptionDetails'].get('text')}", file=sys.stderr)

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass


def note(args, t0: float, what: str) -> None:
    if args.verbose:
        print(f"[{time.monotonic() - t0:6.1f} s] {what}", file=sys.stderr)


def screenshot(args, workdir: Path) -> None:
    t0 = time.monotonic()
    rrd = Path(args.file)
    if not rrd.is_file():
        raise UsageError(f"{rrd}: no such file")
    rerun = shutil.which(args.rerun)
    if rerun is None:
        raise UsageError(f"--rerun {args.rerun}: not found (pip install rerun-sdk)")
    chromium = find_chromium(args.chromium)
    try:
        import websocket  # noqa: F401
    except ImportError:
        raise UsageError("websocket-client is missing: pip install websocket-client (or pip install -e .[view])")
    png = Path(args.png)
    if not png.parent.is_dir():
        raise UsageError(f"--png {png}: no such directory {png.parent}")

    web_port = free_port(args.port)
    grpc_port, devtools_port = free_port(), free_port()
    rerun_log, chromium_log = workdir / "rerun.log", workdir / "chromium.log"
    procs: list[subprocess.Popen] = []
    devtools = None
    try:
        with open(rerun_log, "wb") as log:
            procs.append(
                start(
                    [
                        rerun,
                        str(rrd),
                        "--serve-web",
                        "--bind",
                        "127.0.0.1",
                        "--port",
                        str(grpc_port),
                        "--web-viewer-port",
                        str(web_port),
                        "--hide-welcome-screen",
                    ],
                    log,
                )
            )
        wait_http(f"http://127.0.0.1:{web_port}/", procs[0], "rerun --serve-web", rerun_log)
        note(args, t0, f"rerun serves the web viewer on port {web_port}, the recording on {grpc_port}")
        data_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        page_url = f"http://127.0.0.1:{web_port}/?" + urllib.parse.urlencode(dict(url=data_url, renderer="webgl"))

        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--remote-debugging-port={devtools_port}",
            f"--user-data-dir={workdir / 'profile'}",
            f"--window-size={args.width},{args.height}",
        ]
        if os.geteuid() == 0:
            cmd.append("--no-sandbox")  # Chromium refuses to run as root with its sandbox
        with open(chromium_log, "wb") as log:
            procs.append(start([*cmd, "about:blank"], log))
        wait_http(f"http://127.0.0.1:{devtools_port}/json/version", procs[1], "chromium", chromium_log)
        targets = json.loads(
            wait_http(f"http://127.0.0.1:{devtools_port}/json/list", procs[1], "chromium", chromium_log)
        )
        pages = [t for t in targets if t.get("type") == "page" and "webSocketDebuggerUrl" in t]
        if not pages:
            raise ViewError("chromium opened no page to drive")
        devtools = DevTools(pages[0]["webSocketDebuggerUrl"], verbose=args.verbose)
        note(args, t0, f"chromium is up; opening {page_url}")
        devtools.call("Runtime.enable")
        devtools.call("Page.enable")
        devtools.call(
            "Emulation.setDeviceMetricsOverride",
            width=args.width,
            height=args.height,
            deviceScaleFactor=1,
            mobile=False,
        )
        devtools.call("Page.navigate", url=page_url)
        devtools.pump(args.wait)
        note(args, t0, f"waited {args.wait:g} s; capturing")
        for p, name, log in zip(procs, ("rerun", "chromium"), (rerun_log, chromium_log)):
            if p.poll() is not None:
                raise ViewError(f"{name} exited with status {p.returncode} while the page loaded: {last_line(log)}")
        shot = devtools.call("Page.captureScreenshot", format="png", captureBeyondViewport=False)
        png.write_bytes(base64.b64decode(shot["data"]))
        note(args, t0, f"screenshot written to {png}")
    finally:
        if devtools is not None:
            devtools.close()
        for p in reversed(procs):
            stop(p)
        note(args, t0, "rerun and chromium stopped")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="view_rrd.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="the recording (.rrd)")
    ap.add_argument("--png", required=True, help="write the screenshot here (.png)")
    ap.add_argument(
        "--wait", type=float, default=20.0, help="seconds between opening the page and the screenshot (default 20)"
    )
    ap.add_argument("--width", type=int, default=1600, help="page width [CSS px] (default 1600)")
    ap.add_argument("--height", type=int, default=900, help="page height [CSS px] (default 900)")
    ap.add_argument("--port", type=int, default=0, help="the web viewer's HTTP port (default: a free one)")
    ap.add_argument("--chromium", default=None, help="the Chromium executable (default: found on PATH)")
    ap.add_argument("--rerun", default="rerun", help="the rerun CLI (default: rerun on PATH)")
    ap.add_argument(
        "--keep-logs", default=None, metavar="DIR", help="copy rerun's and chromium's logs here (default: dropped)"
    )
    ap.add_argument("--verbose", action="store_true", help="print the page's console messages")
    args = ap.parse_args(argv)
    if args.wait < 0:
        ap.error(f"--wait {args.wait}: must be >= 0")
    if min(args.width, args.height) < 64:
        ap.error("--width and --height must be at least 64")
    if not 0 <= args.port < 65536:
        ap.error(f"--port {args.port}: not a port")
    if not args.png.lower().endswith(".png"):
        ap.error(f"--png {args.png}: expected a .png path")

    def interrupted(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupted)  # a kill stops rerun and chromium too, as Ctrl-C does
    signal.signal(signal.SIGINT, interrupted)  # also where the shell started this with SIGINT ignored
    workdir = Path(tempfile.mkdtemp(prefix="view_rrd_"))
    try:
        screenshot(args, workdir)
    except ViewError as e:
        ap.exit(e.status, f"{ap.prog}: error: {e}\n")
    except KeyboardInterrupt:
        ap.exit(130, f"{ap.prog}: interrupted\n")
    finally:
        if args.keep_logs:
            Path(args.keep_logs).mkdir(parents=True, exist_ok=True)
            for log in workdir.glob("*.log"):
                shutil.copy(log, Path(args.keep_logs) / log.name)
        shutil.rmtree(workdir, ignore_errors=True)
    print(f"wrote {args.png} ({args.width} x {args.height})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
