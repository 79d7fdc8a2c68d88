"""Live view: a meshcat server bound to 127.0.0.1 only, streamed to, and cleaned up."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

try:
    from conftest_viz import PROBE_RGB, load_mini_robot, red_mask, screenshot
except ImportError:  # tests/ imported as a package
    from tests.conftest_viz import (  # type: ignore[no-redef]
        PROBE_RGB,
        load_mini_robot,
        red_mask,
        screenshot,
    )

pytest.importorskip("meshcat")
pin = pytest.importorskip("pinocchio")
psutil = pytest.importorskip("psutil")

from mmctrl.viz.live import (  # noqa: E402
    LiveViewer,
    PortInUseError,
    ServerTimeoutError,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory):
    return load_mini_robot(tmp_path_factory.mktemp("mini_robot"))


def _listening(pid: int) -> list[tuple[str, int]]:
    conns = psutil.Process(pid).net_connections(kind="inet")
    return [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]


def _port_listened(port: int) -> bool:
    return any(
        c.status == psutil.CONN_LISTEN and c.laddr and c.laddr.port == port
        for c in psutil.net_connections(kind="inet")
    )


def _gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


def _neutral(model) -> np.ndarray:
    return pin.neutral(model)


def test_live_server_listens_on_loopback_only_and_goes_away(robot):
    model, visual = robot
    with LiveViewer(model, visual, web_port=0, quiet=True) as viewer:
        pid = viewer.server_pid
        assert viewer.url == f"http://127.0.0.1:{viewer.web_port_in_use}/static/"
        listening = _listening(pid)
        # one listening socket, the page's: commands go through pipes, no ZMQ port
        assert [port for _, port in listening] == [viewer.web_port_in_use], listening
        assert all(ip == "127.0.0.1" for ip, _ in listening), listening
        assert psutil.Process(pid).children(recursive=True) == []
        assert os.getpgid(pid) == pid  # own process group
        q = _neutral(model)
        for k in range(20):
            q[0] = 0.05 * k
            viewer.update(0.05 * k, q, reference_xy=(0.05 * k, 0.2), reference_heading=0.0)
        viewer.show(q)
        viewer.set_reference_path(np.column_stack([np.linspace(0, 1, 50), np.zeros(50)]))
        viewer.flush_trail()
        assert viewer.frames_sent == 21
        web = viewer.web_port_in_use
    assert _gone(pid)
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    assert not _port_listened(web)
    with socket.socket() as s:  # and it can be bound again
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", web))


def test_live_server_is_stopped_when_the_block_raises(robot):
    model, visual = robot
    pid = None
    with (
        pytest.raises(RuntimeError, match="boom"),
        LiveViewer(model, visual, web_port=0, quiet=True) as viewer,
    ):
        pid = viewer.server_pid
        viewer.show(_neutral(model))
        raise RuntimeError("boom")
    assert pid is not None and _gone(pid)


def test_port_in_use_moves_to_the_next_free_port_or_raises_when_strict(robot):
    model, visual = robot
    blockers = []
    try:
        s = socket.socket()  # a listening socket on the requested port
        s.bind(("127.0.0.1", 0))
        s.listen()
        blockers.append(s)
        web_busy = blockers[0].getsockname()[1]
        with LiveViewer(model, visual, web_port=web_busy, max_port_tries=20, quiet=True) as viewer:
            assert web_busy < viewer.web_port_in_use < web_busy + 20
            viewer.show(_neutral(model))
        with pytest.raises(PortInUseError, match=str(web_busy)):
            LiveViewer(model, visual, web_port=web_busy, strict=True).start()
    finally:
        for s in blockers:
            s.close()


def test_requests_time_out_when_the_server_hangs(robot):
    model, visual = robot
    viewer = LiveViewer(model, visual, web_port=0, timeout=0.5, quiet=True).start()
    pid = viewer.server_pid
    try:
        os.kill(pid, signal.SIGSTOP)
        start = time.monotonic()
        with pytest.raises(ServerTimeoutError):
            viewer.show(_neutral(model))
        assert time.monotonic() - start < 3.0
    finally:
        viewer.close()  # SIGTERM + SIGCONT: a stopped server still goes away
    assert _gone(pid)


def test_realtime_pacing(robot):
    model, visual = robot
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(_neutral(model), (11, 1))
    with LiveViewer(model, visual, web_port=0, realtime_factor=2.0, quiet=True) as viewer:
        start = time.monotonic()
        sent = viewer.play(t, q, fps=10.0)
        elapsed = time.monotonic() - start
    assert sent == 11
    assert 0.45 < elapsed < 2.0, elapsed


def test_server_exits_when_its_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import sys, time
            sys.path.insert(0, {str(ROOT)!r})
            sys.path.insert(0, {str(Path(__file__).parent)!r})
            from conftest_viz import load_mini_robot
            from pathlib import Path
            from mmctrl.viz.live import LiveViewer
            model, visual = load_mini_robot(Path({str(tmp_path)!r}))
            v = LiveViewer(model, visual, web_port=0, quiet=True).start()
            print(v.server_pid, flush=True)
            time.sleep(60)
            """
        )
    )
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    try:
        line = parent.stdout.readline()
        server = int(line)
        assert psutil.pid_exists(server)
    finally:
        parent.kill()  # no atexit, no clean-up: the orphan must notice by itself
        parent.wait()
        parent.stdout.close()
    assert _gone(server, timeout=5.0), "meshcat server outlived its parent"


def test_live_page_shows_the_robot(robot, tmp_path):
    """Chromium loads the page from the 127.0.0.1 server and draws the streamed robot."""
    model, visual = robot
    with LiveViewer(model, visual, colour=PROBE_RGB, tint=1.0, web_port=0, quiet=True) as viewer:
        q = _neutral(model)
        q[0], q[1] = 1.0, -0.8
        viewer.show(q)
        img = screenshot(viewer.url, tmp_path / "live.png")
    mask = red_mask(img, legend=False)
    print(f"\nlive page: {mask.sum()} probe-red pixels")
    assert mask.sum() > 300


def test_frames_reach_a_connected_page(robot):
    """What a browser tab gets over the WebSocket: the scene, then every new frame."""
    import asyncio

    import umsgpack
    from tornado.websocket import websocket_connect

    model, visual = robot

    async def session(viewer: LiveViewer) -> tuple[list[dict], list[dict]]:
        loop = asyncio.get_running_loop()
        port = viewer.web_port_in_use
        conn = await asyncio.wait_for(websocket_connect(f"ws://127.0.0.1:{port}/"), 5)

        async def drain(quiet: float) -> list[dict]:
            got = []
            while True:
                try:
                    msg = await asyncio.wait_for(conn.read_message(), quiet)
                except asyncio.TimeoutError:
                    return got
                assert msg is not None, "websocket closed"
                got.append(umsgpack.unpackb(msg))

        await loop.run_in_executor(None, viewer.wait_for_browser, 5.0)
        scene = await drain(0.5)
        q = pin.neutral(model)
        q[0] = 0.7
        await loop.run_in_executor(None, viewer.show, q)
        frame = await drain(0.5)
        conn.close()
        return scene, frame

    with LiveViewer(model, visual, web_port=0, quiet=True) as viewer:
        scene, frame = asyncio.run(session(viewer))
    assert sum(c["type"] == "set_object" for c in scene) >= len(visual.geometryObjects)
    base = [c for c in frame if c["type"] == "set_transform" and c["path"].endswith("base_link_0")]
    assert len(base) == 1
    matrix = np.array(base[0]["matrix"]).reshape(4, 4).T  # meshcat sends column-major
    assert matrix[0, 3] == pytest.approx(0.7)


def test_wait_for_browser_times_out_without_wedging_the_server(robot):
    model, visual = robot
    with LiveViewer(model, visual, web_port=0, timeout=2.0, quiet=True) as viewer:
        start = time.monotonic()
        with pytest.raises(ServerTimeoutError, match="no browser"):
            viewer.wait_for_browser(timeout=0.3)
        assert time.monotonic() - start < 2.0
        viewer.show(_neutral(model))  # the server still answers


def _ws_session(port: int, headers: dict[str, str]) -> tuple[int | None, list[dict]]:
    """Open ``ws://127.0.0.1:port/`` with ``headers``; (HTTP error code or None, messages)."""
    import asyncio

    import umsgpack
    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    async def run() -> tuple[int | None, list[dict]]:
        request = HTTPRequest(f"ws://127.0.0.1:{port}/", headers=headers, request_timeout=5)
        try:
            conn = await asyncio.wait_for(websocket_connect(request), 5)
        except HTTPClientError as exc:
            return exc.code, []
        got = []
        while True:
            try:
                msg = await asyncio.wait_for(conn.read_message(), 0.5)
            except asyncio.TimeoutError:
                break
            if msg is None:
                break
            got.append(umsgpack.unpackb(msg))
        conn.close()
        return None, got

    return asyncio.run(run())


def _http_get(port: int, host: str, path: str = "/static/", origin: str | None = None) -> int:
    import http.client

    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        conn.putrequest("GET", path, skip_host=True)
        conn.putheader("Host", host)
        if origin is not None:
            conn.putheader("Origin", origin)
        conn.endheaders()
        resp = conn.getresponse()
        resp.read()
        return resp.status
    finally:
        conn.close()


def test_foreign_host_or_origin_is_refused_loopback_gets_the_scene(robot):
    """DNS rebinding: a page on attacker.example resolving to 127.0.0.1 gets nothing."""
    model, visual = robot
    with LiveViewer(model, visual, web_port=0, quiet=True) as viewer:
        viewer.show(_neutral(model))
        port = viewer.web_port_in_use
        refused = [
            {"Host": "attacker.example:7000"},
            {"Host": f"attacker.example:{port}", "Origin": f"http://attacker.example:{port}"},
            {"Host": f"127.0.0.1:{port}", "Origin": "http://attacker.example:7000"},
            {"Host": f"127.0.0.1:{port}", "Origin": f"http://127.0.0.1:{port + 1}"},
            {"Host": f"localhost:{port + 1}"},
            # docs/trust.md: http:// only (the server speaks no TLS; issue 28)
            {"Host": f"127.0.0.1:{port}", "Origin": f"https://127.0.0.1:{port}"},
            {"Host": f"localhost:{port}", "Origin": f"HTTPS://localhost:{port}"},
            {"Host": f"127.0.0.1:{port}", "Origin": "null"},
        ]
        for headers in refused:
            code, got = _ws_session(port, headers)
            assert code == 403 and got == [], headers
        # a page's request for the viewer names its Origin only across origins: refused too
        assert _http_get(port, f"127.0.0.1:{port}", origin=f"https://127.0.0.1:{port}") == 403
        assert _http_get(port, f"127.0.0.1:{port}", origin="http://attacker.example") == 403
        assert _http_get(port, f"127.0.0.1:{port}", origin=f"http://127.0.0.1:{port}") == 200
        assert _http_get(port, "attacker.example:7000") == 403
        assert _http_get(port, f"attacker.example:{port}", "/static/main.min.js") == 403
        assert _http_get(port, "127.0.0.1") == 403  # the port is part of the check
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
            assert _http_get(port, host) == 200, host
        for headers in (
            {"Host": f"localhost:{port}", "Origin": f"http://localhost:{port}"},
            {"Host": f"127.0.0.1:{port}"},  # no Origin: not a browser page
        ):
            code, got = _ws_session(port, headers)
            assert code is None, headers
            assert sum(c["type"] == "set_object" for c in got) >= len(visual.geometryObjects)
        viewer.show(_neutral(model))  # still answering


def test_pages_cannot_talk_back_and_there_is_no_command_port(robot):
    """Messages from a page never reach the viewer's reply channel; only the web port listens."""
    import asyncio

    from tornado.websocket import websocket_connect

    model, visual = robot
    with LiveViewer(model, visual, web_port=0, quiet=True) as viewer:
        port = viewer.web_port_in_use
        assert [p for _, p in _listening(viewer.server_pid)] == [port]

        async def chatter() -> None:
            conn = await websocket_connect(f"ws://127.0.0.1:{port}/")
            for _ in range(5):
                await conn.write_message('{"data": "data:image/png;base64,AAAA"}')
            await asyncio.sleep(0.2)
            conn.close()

        asyncio.run(chatter())
        assert viewer._window is not None
        assert viewer._window.request_web_url() == viewer.url
        viewer.show(_neutral(model))


def test_live_view_confines_dae_textures_to_the_robots_folders(tmp_path, monkeypatch):
    """A COLLADA texture beside the URDF but outside the mesh's own folder is drawn live when
    the robot's folders are passed (as ``run --live`` does), dropped without them."""
    import base64
    import warnings

    import mmctrl.viz.live as live_module
    from mmctrl.cli import main
    from mmctrl.model.resources import AssetWarning
    from mmctrl.model.robot import load_robot

    try:
        from test_trust_files import DAE, PNG, URDF, _scenario_text
    except ImportError:  # tests/ imported as a package
        from tests.test_trust_files import (  # type: ignore[no-redef]
            DAE,
            PNG,
            URDF,
            _scenario_text,
        )

    folder = tmp_path / "robot"
    (folder / "sub").mkdir(parents=True)
    (folder / "tex.png").write_bytes(PNG)
    (folder / "sub" / "tex.dae").write_text(
        DAE.format(images='<image id="t"><init_from>../tex.png</init_from></image>'),
        encoding="utf-8",
    )
    urdf = folder / "mm.urdf"
    urdf.write_text(URDF.format(mesh="sub/tex.dae"), encoding="utf-8")
    robot = load_robot(urdf, visuals=True)
    assert robot.asset_folders() == (folder.resolve(),)
    png = base64.b64encode(PNG)

    def scene_bytes(asset_roots) -> bytes:
        with LiveViewer(
            robot.model, robot.visual_model, asset_roots=asset_roots, web_port=0, quiet=True
        ) as viewer:
            viewer.show(pin.neutral(robot.model))
            code, got = _ws_session(viewer.web_port_in_use, {})
        assert code is None and got
        return repr(got).encode()

    assert png in scene_bytes(robot.asset_folders())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert png not in scene_bytes(None)
    assert any(issubclass(w.category, AssetWarning) for w in caught)

    # `run --live` hands the viewer the robot's folders
    seen: dict[str, object] = {}

    class Spy(LiveViewer):
        def __init__(self, *args, **kwargs):
            seen.update(kwargs)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(live_module, "LiveViewer", Spy)
    (folder / "sc.toml").write_text(_scenario_text("mm.urdf"), encoding="utf-8")
    argv = ["run", str(folder / "sc.toml"), "--controller", "ctc", "--live", "--port", "0"]
    argv += ["--out", str(tmp_path / "out"), "--quiet", "--no-figures"]
    assert main(argv) == 0
    assert seen["asset_roots"] == (folder.resolve(),)
