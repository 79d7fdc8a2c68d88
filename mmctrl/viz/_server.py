"""A meshcat server that listens on a loopback address only, driven through its own pipes.

meshcat's own ``meshcat.servers.zmqserver`` serves the viewer and its WebSocket on every
interface (``app.listen(port)`` with no address), answers any ``Host`` header (so a page on a
foreign domain that resolves to 127.0.0.1 can read the scene: DNS rebinding), and takes drawing
commands on a ZMQ port that any local user may connect to. This launcher reuses meshcat's
scene tree and WebSocket bridge, but:

* the web server binds ``--host`` (an IPv4 loopback address) only;
* every HTTP and WebSocket request must carry ``Host: 127.0.0.1:PORT``, ``localhost:PORT`` or
  ``[::1]:PORT`` (PORT the served port), else it gets 403; a request's ``Origin`` (the
  WebSocket's and any other) must be absent or ``http://`` followed by one of those hosts
  (``https://`` is refused: tornado's own check ignores the scheme); messages from pages are
  ignored;
* there is no ZMQ socket: commands arrive on this process's stdin from the process that
  started it, and replies leave on its stdout. No port to connect to, nothing to authenticate.

::

    python -m mmctrl.viz._server --host 127.0.0.1 --web-port 7000

A requested port in use is replaced by the next free one (up to ``--max-tries`` ports), unless
``--strict``; port 0 lets the OS pick. On stdout it first prints the text lines ``web_url=...``
and ``ready``, or one ``error=...`` line and exits with status 2. From then on both pipes carry
frames: a 4-byte big-endian length, then a msgpack list. A request is ``[seq, cmd, *args]``
(meshcat's ZMQ frames: ``[b"set_object", path, data]``, ``[b"url"]``, and ``[b"wait",
b"2.5"]``, a bounded wait for a browser answered ``ok`` or ``timeout``); its reply is
``[seq, reply]``. The server exits when stdin closes, when its parent process
(``--parent-pid``) goes away, and cleanly on SIGTERM / SIGINT.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import signal
import struct
import sys
import time
from typing import Any

EXIT_BIND_ERROR = 2
MAX_FRAME_BYTES = 1 << 30  # a request larger than this is a broken stream, not a mesh
FRAME_HEADER = struct.Struct(">I")

__all__ = ["FRAME_HEADER", "allowed_hosts", "origin_allowed", "pack_frame", "main"]


class BindError(OSError):
    """A requested port (or every port tried) was in use."""


def _candidates(port: int, strict: bool, max_tries: int) -> list[int]:
    if port == 0 or strict:
        return [port]
    return [p for p in range(port, port + max(1, max_tries)) if p <= 65535]


def allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The ``Host`` header values accepted for a server bound to ``host:port``."""
    names = {"127.0.0.1", "localhost", "[::1]", host}
    return frozenset(f"{name}:{port}" for name in names)


def origin_allowed(origin: str | None, hosts: frozenset[str]) -> bool:
    """A WebSocket ``Origin`` is accepted when absent or ``http://`` + an allowed host."""
    if origin is None:
        return True
    return origin.strip().lower() in {f"http://{h}" for h in hosts}


def pack_frame(items: list[Any]) -> bytes:
    """One frame of the pipe protocol: length prefix + msgpack list."""
    import umsgpack

    payload = umsgpack.packb(items)
    return FRAME_HEADER.pack(len(payload)) + payload


def make_bridge(host: str, web_port: int, strict: bool, max_tries: int, out: Any) -> Any:
    """A meshcat bridge bound to ``host`` only; replies go to ``out.write(bytes)``."""
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import tornado.web
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

    class HostCheck:
        bridge: Any

        def host_ok(self) -> bool:
            """The Host is a loopback name with the served port, and an Origin, if the
            request has one, is ``http://`` + such a host. Checked here for every request:
            tornado's own cross-origin test (6.6) compares only the Origin's host with the
            Host header, scheme ignored (``https://127.0.0.1:PORT`` passed), and trusts
            ``Sec-Fetch-Site``."""
            headers = self.request.headers  # type: ignore[attr-defined]
            value = headers.get("Host", "")
            if value.strip().lower() not in self.bridge.allowed_hosts:
                return False
            return origin_allowed(headers.get("Origin"), self.bridge.allowed_hosts)

    class GuardedStatic(HostCheck, StaticFileHandlerNoCache):
        def initialize(self, bridge: Any, **kwargs: Any) -> None:  # type: ignore[override]
            self.bridge = bridge
            super().initialize(**kwargs)

        def prepare(self) -> None:
            if not self.host_ok():
                raise tornado.web.HTTPError(403, "Host or Origin not allowed")

    class GuardedWebSocket(HostCheck, WebSocketHandler):
        async def get(self, *args: Any, **kwargs: Any) -> None:
            if not self.host_ok():
                self.set_status(403)
                self.finish("Host or Origin not allowed")
                return
            await super().get(*args, **kwargs)

        def check_origin(self, origin: str) -> bool:
            return origin_allowed(origin, self.bridge.allowed_hosts)

        def on_message(self, message: Any) -> None:
            """A page has nothing to tell the server (meshcat's image capture is not used)."""

    class _Reply:
        """Stands in for meshcat's REP socket: ``send`` answers the current request."""

        def __init__(self, bridge: Any) -> None:
            self.bridge = bridge

        def send(self, data: bytes) -> None:
            self.bridge.reply(self.bridge.seq, data)

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge, without its bind-everything ``__init__`` and without ZMQ."""

        def __init__(self) -> None:  # noqa: D107 - deliberately not calling super().__init__
            self.host = host
            self.websocket_pool: set[Any] = set()
            self.allowed_hosts: frozenset[str] = frozenset()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.tree = SceneTree()
            self.seq = 0
            self.zmq_socket = self.zmq_stream = _Reply(self)
            self.zmq_url = ""
            sockets = None
            last: Exception | None = None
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
            self.allowed_hosts = allowed_hosts(host, self.fileserver_port)
            self.web_url = f"http://{host}:{self.fileserver_port}/static/"

        def make_app(self) -> Any:
            static = {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML, "bridge": self}
            return tornado.web.Application(
                [
                    (r"/static/(.*)", GuardedStatic, static),
                    (r"/", GuardedWebSocket, {"bridge": self}),
                ]
            )

        def reply(self, seq: int, data: bytes) -> None:
            out.write(pack_frame([seq, data]))

        def handle_request(self, seq: int, frames: list[bytes]) -> None:
            self.seq = seq
            if not frames:
                self.reply(seq, b"error: empty request")
            elif frames[0] == b"wait":
                limit = float(frames[1]) if len(frames) > 1 and frames[1] else None
                deadline = None if limit is None else time.monotonic() + limit
                self._reply_when_connected(seq, deadline)
            elif frames[0] in (b"capture_image", b"get_scene"):
                self.reply(seq, b"error: not supported by this server")
            else:
                self.handle_zmq(frames)

        def _reply_when_connected(self, seq: int, deadline: float | None) -> None:
            if self.websocket_pool:
                self.reply(seq, b"ok")
            elif deadline is not None and time.monotonic() >= deadline:
                self.reply(seq, b"timeout")
            else:
                self.ioloop.call_later(0.05, lambda: self._reply_when_connected(seq, deadline))

        def wait_for_websockets(self) -> None:
            self._reply_when_connected(self.seq, None)

    return LoopbackBridge()


async def _serve_requests(bridge: Any, stream: Any) -> None:
    """Read framed requests from ``stream`` (stdin) until it closes."""
    import umsgpack
    from tornado.iostream import StreamClosedError

    while True:
        try:
            (size,) = FRAME_HEADER.unpack(await stream.read_bytes(FRAME_HEADER.size))
            if size > MAX_FRAME_BYTES:
                print(f"request of {size} bytes refused; closing", file=sys.stderr)
                return
            items = umsgpack.unpackb(await stream.read_bytes(size)) if size else []
        except StreamClosedError:
            return
        if not isinstance(items, list) or not items or not isinstance(items[0], int):
            print("malformed request; closing", file=sys.stderr)
            return
        frames = [x if isinstance(x, bytes) else str(x).encode() for x in items[1:]]
        bridge.handle_request(items[0], frames)


def _check_host(host: str) -> str:
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise SystemExit(f"--host must be a numeric loopback address, got {host!r}") from None
    if not addr.is_loopback or addr.version != 4:
        raise SystemExit(f"--host must be an IPv4 loopback address (127.x.x.x), got {host!r}")
    return host


def main(argv: list[str] | None = None) -> int:
    """Entry point: bind, report the URL on stdout, serve until told to stop."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--web-port", type=int, default=7000)
    parser.add_argument("--strict", action="store_true", help="fail if the port is in use")
    parser.add_argument("--max-tries", type=int, default=100)
    parser.add_argument("--parent-pid", type=int, default=None)
    args = parser.parse_args(argv)
    host = _check_host(args.host)
    if not 0 <= args.web_port <= 65535:
        raise SystemExit("--web-port must lie in [0, 65535]")

    import tornado.ioloop
    from tornado.iostream import PipeIOStream

    # The reply channel is a private copy of stdout; fd 1 itself goes to stderr, so a stray
    # print (meshcat prints on errors) can never corrupt a frame.
    channel_fd = os.dup(1)
    os.set_inheritable(channel_fd, False)
    out = PipeIOStream(channel_fd)
    try:
        bridge = make_bridge(host, args.web_port, args.strict, args.max_tries, out)
    except BindError as exc:
        print(f"error={exc}", flush=True)
        return EXIT_BIND_ERROR
    print(f"web_url={bridge.web_url}", flush=True)
    print("ready", flush=True)
    sys.stdout.flush()
    os.dup2(2, 1)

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

    async def requests() -> None:
        await _serve_requests(bridge, PipeIOStream(0))
        loop.stop()  # stdin closed: the viewer is gone

    loop.add_callback(requests)
    try:
        loop.start()
    except SystemExit:
        pass
    finally:
        try:
            bridge.http_server.stop()
            out.close()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
