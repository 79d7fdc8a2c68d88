"""The command line of a headless Chromium that opens a replay offline: one list for the
browser tests (``tests/conftest_viz.py``) and the replay benchmark
(``benchmarks/replay_size.py``), so that both measure the same browser.

Software rendering (SwiftShader, no GPU), no sandbox (containers run it as root), no
background traffic, an 800 x 600 window; :data:`OFFLINE_FLAGS` make every network load
fail (a replay is a self-contained file and must draw without the network).
"""

from __future__ import annotations

__all__ = ["CHROMIUM_FLAGS", "OFFLINE_FLAGS"]

#: headless, software rendering, no background networking, an 800 x 600 window
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--window-size=800,600",
)
#: no network at all for ``file://`` pages: any http(s) load fails (the proxy refuses, no DNS)
OFFLINE_FLAGS = ("--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND")
