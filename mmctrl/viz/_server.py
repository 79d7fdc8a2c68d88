"""A meshcat server that listens on a loopback address only.

meshcat's own ``meshcat.servers.zmqserver`` serves the viewer and its WebSocket on every
interface (``app.listen(port)`` with no address). This launcher reuses its ZMQ <-> WebSocket
bridge but binds both the ZMQ socket and the web server to ``--host`` (a loopback address)::

    python -m mmctrl.viz._server --host 127.0.0.1 --zmq-port 6000 --web-port 7000

A requested port in use is replaced by the next free one (up to ``--max-tries`` ports), unless
``--strict``; port 0 lets the OS pick. On stdout it prints ``zmq_url=...``, ``web_url=...`` and
``ready``, or one ``error=...`` line and exits with status 2. It exits by itself when its parent
process (``--parent-pid``) goes away, and cleanly on SIGTERM / SIGINT. ``wait`` may carry a
time limit (``[b"wait", b"2.5"]``, answered ``ok`` or ``timeout``) and never wedges the socket.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import signal
import sys
import time
from typing import Any

EXIT_BIND_ERROR = 2


class BindError(OSError):
    """A requested port (or every port tried) was in use."""


def _candidates(port: int, strict: bool, max_tries: int) -> list[int]:
    if port == 0 or strict:
        return [port]
    return [p for p in range(port, port + max(1, max_tries)) if p <= 65535]


def make_bridge(host: str, zmq_port: int, web_port: int, strict: bool, max_tries: int) -> Any:
    """Build a meshcat ``ZMQWebSocketBridge`` whose sockets are bound to ``host`` only."""
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import zmq
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge, without its bind-everything ``__init__``."""

        def __init__(self) -> None:  # noqa: D107 - deliberately not calling super().__init__
            self.host = host
            self.websocket_pool: set[Any] = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.tree = SceneTree()
            self.zmq_socket: Any = None
            self.zmq_stream: Any = None
            last: Exception | None = None
            for port in _candidates(zmq_port, strict, max_tries):
                url = f"tcp://{host}:{port}" if port else f"tcp://{host}:*"
                try:
                    self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(url)
                except zmq.ZMQError as exc:
                    last = exc
                    continue
                self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
                break
            if self.zmq_socket is None:
                raise BindError(f"no free ZMQ port on {host} from {zmq_port} ({last})")
            sockets = None
            for port in _candidates(web_port, strict, max_tries):
                try:
                    sockets = tornado.netutil.bind_sockets(port, address=host)
                except OSError as exc:
                    last = exc
                    continue
                break
            if not sockets:
                raise BindError(f"no free web port on {host} from {web_port} ({last})")
            server = tornado.httpserver.HTTPServer(self.app)
            server.add_sockets(sockets)
            self.http_server = server
            self.fileserver_port = sockets[0].getsockname()[1]
            self.web_url = f"http://{host}:{self.fileserver_port}/static/"

        def handle_zmq(self, frames: list[bytes]) -> None:
            """meshcat's handler, with a bounded ``wait`` (``[b"wait", b"<seconds>"]``)."""
            if frames and frames[0] == b"wait":
                limit = float(frames[1]) if len(frames) > 1 and frames[1] else None
                deadline = None if limit is None else time.monotonic() + limit
                self._reply_when_connected(deadline)
                return
            super().handle_zmq(frames)

        def _reply_when_connected(self, deadline: float | None) -> None:
            # Reply through the stream, not the raw socket: meshcat's own wait_for_websockets
            # sends on the raw socket from a timer, after which the stream never sees the next
            # request (the ZMQ fd is edge-triggered) and every later command hangs.
            if self.websocket_pool:
                self.zmq_stream.send(b"ok")
            elif deadline is not None and time.monotonic() >= deadline:
                self.zmq_stream.send(b"timeout")
            else:
                self.ioloop.call_later(0.05, lambda: self._reply_when_connected(deadline))

        def wait_for_websockets(self) -> None:
            self._reply_when_connected(None)

    return LoopbackBridge()


def _check_host(host: str) -> str:
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise SystemExit(f"--host must be a numeric loopback address, got {host!r}") from None
    if not addr.is_loopback or addr.version != 4:
        raise SystemExit(f"--host must be an IPv4 loopback address (127.x.x.x), got {host!r}")
    return host


def main(argv: list[str] | None = None) -> int:
    """Entry point: bind, report the URLs on stdout, serve until told to stop."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--zmq-port", type=int, default=6000)
    parser.add_argument("--web-port", type=int, default=7000)
    parser.add_argument("--strict", action="store_true", help="fail if a port is in use")
    parser.add_argument("--max-tries", type=int, default=100)
    parser.add_argument("--parent-pid", type=int, default=None)
    args = parser.parse_args(argv)
    host = _check_host(args.host)
    for name in ("zmq_port", "web_port"):
        if not 0 <= getattr(args, name) <= 65535:
            raise SystemExit(f"--{name.replace('_', '-')} must lie in [0, 65535]")

    import tornado.ioloop

    try:
        bridge = make_bridge(host, args.zmq_port, args.web_port, args.strict, args.max_tries)
    except BindError as exc:
        print(f"error={exc}", flush=True)
        return EXIT_BIND_ERROR
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    print("ready", flush=True)
    # Nobody reads stdout from here on: a full pipe must never block the server.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)

    loop = tornado.ioloop.IOLoop.current()

    def on_signal(signum: int, _frame: Any) -> None:
        raise SystemExit(0)  # unwinds loop.start() into the clean-up below

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if args.parent_pid is not None:
        parent = args.parent_pid

        def watch_parent() -> None:
            if os.getppid() != parent:
                loop.stop()

        tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
    try:
        loop.start()
    except SystemExit:
        pass
    finally:
        try:
            bridge.http_server.stop()
            bridge.zmq_stream.close()
            bridge.zmq_socket.close(linger=0)
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
