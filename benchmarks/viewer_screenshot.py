"""A screenshot of the default layout of a recording in rerun's web viewer (headless Chromium).

Not part of the test suite: it flies a scenario (the paper's three-waypoint flight by
default), serves the recording with ``rerun --serve-web`` on localhost, opens the web viewer
in Debian's Chromium (``apt-get install chromium``) with WebGL on SwiftShader (no GPU), and
saves the window as a PNG, so the look of the paper's figures in the viewer is checked by
eye (references drawn as steps, the +-bound lines, the legends off the curves):

    python benchmarks/viewer_screenshot.py                       # docs/figures/viewer_default.png
    python benchmarks/viewer_screenshot.py --compare bounded_ude,ude -o /tmp/compare.png

Only localhost traffic: Chromium runs with its background networking off.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import quote

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise SystemExit(f"nothing listens on port {port} after {timeout:g} s")


def _capture(port: int) -> bytes:
    """Page.captureScreenshot over the DevTools protocol (a minimal WebSocket client)."""
    import base64
    import json
    import struct
    import urllib.request

    pages = json.loads(
        urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=20).read()
    )
    ws_url = next(p["webSocketDebuggerUrl"] for p in pages if p.get("type") == "page")
    path = "/" + ws_url.split("/", 3)[3]
    sock = socket.create_connection(("127.0.0.1", port), timeout=60)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += sock.recv(4096)
    buf = buf.split(b"\r\n\r\n", 1)[1]
    msg = json.dumps(
        {"id": 1, "method": "Page.captureScreenshot", "params": {"format": "png"}}
    ).encode()
    mask = os.urandom(4)
    head = bytes([0x81]) + (
        bytes([0x80 | len(msg)])
        if len(msg) < 126
        else bytes([0x80 | 126]) + struct.pack(">H", len(msg))
    )
    sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(msg)))

    def need(n: int) -> bytes:
        nonlocal buf
        while len(buf) < n:
            chunk = sock.recv(1 << 20)
            if not chunk:
                raise SystemExit("the browser closed the DevTools connection")
            buf += chunk
        out, buf = buf[:n], buf[n:]
        return out

    while True:  # frames until the reply to id 1 (events may come first)
        b0, b1 = need(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", need(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", need(8))[0]
        payload = need(n)
        if b0 & 0x0F == 1:
            reply = json.loads(payload)
            if reply.get("id") == 1:
                sock.close()
                return base64.b64decode(reply["result"]["data"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/three_waypoint.yaml"))
    ap.add_argument("-o", "--out", default=str(ROOT / "docs/figures/viewer_default.png"))
    ap.add_argument("--compare", help="comma-separated controllers: a comparison recording")
    ap.add_argument("--size", default="1800,1000", help="window width,height in px")
    ap.add_argument(
        "--wait",
        type=float,
        default=60.0,
        help="s to wait before the screenshot (the viewer loads its wasm)",
    )
    args = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("no chromium here: apt-get install chromium")
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    with tempfile.TemporaryDirectory(prefix="mambo-sim-shot-") as tmp:
        rec = Path(tmp) / "run.rrd"
        cmd = [sys.executable, "-m", "mambo_sim.cli"]
        if args.compare:
            cmd += ["compare", args.scenario, "--controllers", args.compare]
        else:
            cmd += ["run", args.scenario]
        subprocess.run([*cmd, "-o", str(rec), "-q"], check=True, env=env, cwd=ROOT)
        web, grpc = _free_port(), _free_port()
        server = subprocess.Popen(
            [rerun, "--serve-web", str(rec), "--web-viewer-port", str(web), "--port", str(grpc)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            _wait_listening(web)
            _wait_listening(grpc)
            url = (
                f"http://127.0.0.1:{web}/?renderer=webgl&url="
                f"{quote(f'rerun+http://127.0.0.1:{grpc}/proxy', safe='')}"
            )
            out = Path(args.out).resolve()
            out.parent.mkdir(parents=True, exist_ok=True)
            profile = Path(tmp) / "chromium-profile"
            cdp = _free_port()
            browser = subprocess.Popen(
                [
                    chromium,
                    *CHROMIUM_FLAGS,
                    f"--user-data-dir={profile}",
                    f"--window-size={args.size}",
                    f"--remote-debugging-port={cdp}",
                    url,
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            try:
                _wait_listening(cdp)
                time.sleep(args.wait)  # the viewer loads its wasm and the recording
                out.write_bytes(_capture(cdp))
            finally:
                os.killpg(browser.pid, signal.SIGKILL)
                browser.wait(timeout=20)
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=20)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
