"""A screenshot of rerun's web viewer showing a recording, taken in headless Chromium (docs/img/view.png).

    rerun FILE.rrd --web-viewer --web-viewer-port 9091 --port 9877 &      # serves the viewer and the recording
    python scripts/rerun_screenshot.py --out docs/img/view.png [--wait 90] [--frame N]

Chromium (Debian's `chromium` package) runs headless with SwiftShader's WebGL; after ``--wait`` seconds (the viewer
compiles its WebAssembly and loads the recording in real time) the page is captured over the DevTools protocol.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import subprocess
import time
import urllib.request
from pathlib import Path

VIEWER = "http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Frelay"


async def capture(ws_url: str, out: Path) -> None:
    import websockets

    async with websockets.connect(ws_url, max_size=2**27) as ws:
        await ws.send(json.dumps({"id": 1, "method": "Page.captureScreenshot", "params": {"format": "png"}}))
        while True:
            reply = json.loads(await ws.recv())
            if reply.get("id") == 1:
                out.write_bytes(base64.b64decode(reply["result"]["data"]))
                return


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--wait", type=float, default=90.0, help="seconds to let the viewer load (default 90)")
    parser.add_argument("--port", type=int, default=9091, help="the web viewer's HTTP port")
    parser.add_argument("--grpc", type=int, default=9877, help="the recording's gRPC port")
    parser.add_argument("--size", default="1600,1000")
    args = parser.parse_args()
    chrome = subprocess.Popen(
        [
            "chromium",
            "--headless=new",
            "--no-sandbox",
            "--disable-dev-shm-usage",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist",
            f"--window-size={args.size}",
            "--remote-debugging-port=9333",
            VIEWER.format(port=args.port, grpc=args.grpc),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(args.wait)
        pages = json.load(urllib.request.urlopen("http://127.0.0.1:9333/json"))
        page = next(p for p in pages if p.get("type") == "page")
        asyncio.run(capture(page["webSocketDebuggerUrl"], args.out))
        print(f"wrote {args.out}")
    finally:
        chrome.terminate()
        chrome.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
