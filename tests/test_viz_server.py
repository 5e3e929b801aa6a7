"""The Meshcat server: loopback only, next free port, drained pipes, clean close, faults.

The socket checks read the server's own socket table (psutil); nothing here sends
traffic anywhere but 127.0.0.1.
"""

from __future__ import annotations

import ipaddress
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import psutil
import pytest

from course_lib.viz import meshcat_server as srv

pytestmark = pytest.mark.timeout(120)


def listening(pid: int):
    return [c for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def server():
    s = srv.MeshcatServer(web_port=free_port(), zmq_port=free_port())
    yield s
    s.close()


def test_listens_on_loopback_only(server):
    socks = listening(server.pid)
    ports = {c.laddr.port for c in socks}
    assert server.web_port in ports and server.zmq_port in ports
    for c in socks:
        assert ipaddress.ip_address(c.laddr.ip).is_loopback, c
    assert server.web_url.startswith(f"http://127.0.0.1:{server.web_port}/")


def test_a_port_in_use_moves_to_the_next_free_one():
    port = free_port()
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", port))
        blocker.listen()
        with srv.MeshcatServer(web_port=port, zmq_port=free_port()) as s:
            assert s.web_port > port
            assert s.web_port in {c.laddr.port for c in listening(s.pid)}


def test_close_leaves_no_process_and_no_socket(server):
    vis = server.visualizer()
    vis["box"].set_transform(np.eye(4))
    pid = server.pid
    server.close()
    assert gone(pid)
    assert not server.is_alive()
    assert vis.window.zmq_socket.closed
    assert server.process.stdout.closed and server.process.stderr.closed
    with pytest.raises(srv.MeshcatServerError, match="not running"):
        server.visualizer()
    server.close()  # twice is fine


def test_server_that_cannot_start_raises_a_clear_error():
    # 192.0.2.1 (TEST-NET-1) is a valid address that no interface of this machine holds:
    # binding to it fails, as it would for a mistyped address.
    with pytest.raises(srv.MeshcatServerError, match=r"(?s)exited with code 1.*cannot serve on 192.0.2.1.*without the 3D view"):
        srv.MeshcatServer(host="192.0.2.1", web_port=free_port(), zmq_port=free_port())


def test_bad_host_and_port_are_rejected():
    with pytest.raises(ValueError, match="host: got 'my laptop'"):
        srv.resolve_host("my laptop")
    with pytest.raises(ValueError, match="web_port: got 70000"):
        srv.MeshcatServer(web_port=70000)
    assert srv.resolve_host("localhost") == "127.0.0.1"


def test_host_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv(srv.HOST_ENV, "::1")
    assert srv.resolve_host() == "::1"
    monkeypatch.delenv(srv.HOST_ENV)
    assert srv.resolve_host() == "127.0.0.1"


def test_one_shared_server_per_kernel():
    try:
        a = srv.shared_server(web_port=free_port())
        b = srv.shared_server()
        assert a is b and a.is_alive()
        pid = a.pid
    finally:
        srv.close_shared_server()
    assert gone(pid)


def _websocket_open_close(port: int) -> None:
    """One browser-like visit: a WebSocket handshake on loopback, then hang up."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                  b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  b"Sec-WebSocket-Version: 13\r\n\r\n")
        assert s.recv(1024).startswith(b"HTTP/1.1 101")


def test_many_browser_connections_do_not_hang_the_server(server):
    # Each visit makes the server print two lines (~250 bytes) to stderr; 800 visits are
    # far more than a 64 KiB pipe holds, so an undrained server would block here.
    vis = server.visualizer()
    for _ in range(800):
        _websocket_open_close(server.web_port)
    start = time.monotonic()
    vis["box"].set_transform(np.eye(4))  # answered only if the server is not stuck
    assert time.monotonic() - start < 5
    assert "opened:" in server.output()


def test_server_stops_when_its_kernel_is_killed(tmp_path):
    script = textwrap.dedent("""
        import sys, time
        from course_lib.viz.meshcat_server import MeshcatServer
        s = MeshcatServer(web_port=int(sys.argv[1]), zmq_port=int(sys.argv[2]))
        print(s.pid, flush=True)
        time.sleep(600)
    """)
    kernel = subprocess.Popen([sys.executable, "-c", script, str(free_port()), str(free_port())],
                              stdout=subprocess.PIPE, text=True)
    try:
        server_pid = int(kernel.stdout.readline())
        assert psutil.pid_exists(server_pid)
        os.kill(kernel.pid, signal.SIGKILL)  # no atexit, no cleanup: only the watchdog
        kernel.wait(10)
        assert gone(server_pid, timeout=10)
    finally:
        if kernel.poll() is None:
            kernel.kill()
        kernel.stdout.close()
