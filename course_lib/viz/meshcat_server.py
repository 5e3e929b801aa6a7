"""The Meshcat server of a kernel: started by us, bound to loopback, shared, closed cleanly.

meshcat 0.3.2 starts its server in a way that does not suit a course machine
(docs/meshcat.md, "The server"): it listens on every interface, nobody drains its pipes (it
hangs after some hundreds of browser connections), ``Visualizer.close()`` raises, and it
outlives a killed kernel. `MeshcatServer` binds the web server to 127.0.0.1 unless asked
(or ``COURSE_LIB_MESHCAT_HOST``) and zmq always, moves past ports in use, drains both pipes
in daemon threads, closes sockets, process and pipes in `close()` (and at exit; the server
also stops when its kernel is gone), and raises `MeshcatServerError` with the server's last
output when it cannot start, so a lesson can go on without 3D. `shared_server()` gives one
server per kernel.
"""

from __future__ import annotations

import atexit
import collections
import ipaddress
import os
import subprocess
import sys
import threading
import time
import warnings
import weakref
from pathlib import Path

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")
    import meshcat
    import meshcat.visualizer
import zmq

from course_lib.validation import check_int, check_positive

DEFAULT_HOST = "127.0.0.1"
HOST_ENV = "COURSE_LIB_MESHCAT_HOST"
DEFAULT_WEB_PORT = 7000
DEFAULT_ZMQ_PORT = 6000
_BRIDGE = Path(__file__).with_name("_meshcat_bridge.py")
_REPLY_TIMEOUT_MS = 10_000  # a server that does not answer a command in 10 s is gone


class MeshcatServerError(RuntimeError):
    """The Meshcat server could not be started or stopped answering."""


def resolve_host(host: str | None = None) -> str:
    """The address the web server will listen on: ``host``, else $COURSE_LIB_MESHCAT_HOST,
    else 127.0.0.1. Only IP literals (and ``localhost``) are accepted, so no name lookup
    is needed and the choice to listen beyond loopback is always explicit."""
    value = host if host is not None else os.environ.get(HOST_ENV, DEFAULT_HOST)
    value = value.strip() if isinstance(value, str) else value
    if value == "localhost":
        return DEFAULT_HOST
    try:
        ipaddress.ip_address(value if isinstance(value, str) else "")  # not an int address
    except ValueError:
        raise ValueError(f"host: got {value!r}, expected an IP address such as '127.0.0.1' "
                         "(or '0.0.0.0' to listen on every interface)") from None
    return value


class _Drain:
    """Reads one pipe line by line in a daemon thread, so the server never blocks on a
    full pipe; keeps the last lines for error messages and the lines that match a key."""

    def __init__(self, pipe, keys=()):
        self.pipe = pipe
        self.tail: collections.deque[str] = collections.deque(maxlen=40)
        self.found: dict[str, str] = {}
        self._keys = tuple(keys)
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, name="meshcat-drain", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for raw in iter(self.pipe.readline, b""):
                line = raw.decode("utf-8", "replace").rstrip()
                self.tail.append(line)
                for key in self._keys:
                    if line.startswith(key + "="):
                        self.found.setdefault(key, line[len(key) + 1:])
                if self._keys and all(k in self.found for k in self._keys):
                    self.ready.set()
        except (OSError, ValueError):  # the pipe was closed under us: the server is gone
            pass
        finally:
            self.ready.set()


class _Window(meshcat.visualizer.ViewerWindow):
    """A zmq connection to a running server: it does not start one or ask for its URL, a
    dead server raises (reply timeout) instead of hanging, and it closes with linger 0."""

    def __init__(self, zmq_url: str, web_url: str):  # noqa: D107 (the parent's is not called)
        self.server_proc, self.zmq_url, self.web_url = None, zmq_url, web_url
        self.connect_zmq()

    def connect_zmq(self) -> None:
        self.zmq_socket = self.context.socket(zmq.REQ)
        self.zmq_socket.setsockopt(zmq.RCVTIMEO, _REPLY_TIMEOUT_MS)
        self.zmq_socket.setsockopt(zmq.SNDTIMEO, _REPLY_TIMEOUT_MS)
        self.zmq_socket.setsockopt(zmq.LINGER, 0)
        self.zmq_socket.connect(self.zmq_url)

    def send(self, command) -> None:
        try:
            super().send(command)
        except zmq.Again:
            raise MeshcatServerError(
                f"the Meshcat server at {self.zmq_url} did not answer within "
                f"{_REPLY_TIMEOUT_MS / 1000:.0f} s") from None

    def close(self) -> None:
        if not self.zmq_socket.closed:
            self.zmq_socket.close(linger=0)


_OPEN_SERVERS: weakref.WeakSet[MeshcatServer] = weakref.WeakSet()


class MeshcatServer:
    """One Meshcat server process; `visualizer()` gives connections to it. ``web_port`` /
    ``zmq_port`` are the first ports tried; ``start_timeout`` (s) waits for its URLs."""

    def __init__(self, host: str | None = None, web_port: int = DEFAULT_WEB_PORT,
                 zmq_port: int = DEFAULT_ZMQ_PORT, start_timeout: float = 30.0):
        self.host = resolve_host(host)
        check_int("web_port", web_port, 1, 65535)  # a TCP port
        check_int("zmq_port", zmq_port, 1, 65535)
        check_positive("start_timeout", start_timeout)
        self._windows: list[_Window] = []
        self._closed = False
        env = dict(os.environ)
        meshcat_root = str(Path(meshcat.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (meshcat_root, env.get("PYTHONPATH")) if p)
        command = [sys.executable, "-u", str(_BRIDGE), "--host", self.host,
                   "--web-port", str(web_port), "--zmq-port", str(zmq_port),
                   "--parent-pid", str(os.getpid())]
        # A new session: an interrupted notebook cell (SIGINT to the group) leaves it alone.
        self.process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, env=env, start_new_session=True)
        self._stdout = _Drain(self.process.stdout, keys=("zmq_url", "web_url"))
        self._stderr = _Drain(self.process.stderr)
        _OPEN_SERVERS.add(self)
        self._wait_ready(start_timeout)
        self.zmq_url = self._stdout.found["zmq_url"]
        self.web_url = self._stdout.found["web_url"]
        self.web_port = int(self.web_url.rsplit(":", 1)[1].split("/")[0])
        self.zmq_port = int(self.zmq_url.rsplit(":", 1)[1])

    def _wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not self._stdout.ready.wait(0.05):
            if self.process.poll() is not None or time.monotonic() > deadline:
                break
        if "web_url" in self._stdout.found and self.process.poll() is None:
            return
        if self._stdout.ready.is_set():  # stdout closed: the process is exiting
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        code = self.process.poll()
        self._stderr.thread.join(1.0)
        why = (f"exited with code {code}" if code is not None
               else f"did not report its address within {timeout:g} s")
        output = "\n".join(list(self._stderr.tail)[-8:] + list(self._stdout.tail)[-4:])
        self.close()
        raise MeshcatServerError(
            f"the Meshcat server (host {self.host}) {why}; its last output:\n{output}\n"
            "The lesson can go on without the 3D view.")

    @property
    def pid(self) -> int:
        return self.process.pid

    def is_alive(self) -> bool:
        """True while the server process runs and `close()` has not been called."""
        return not self._closed and self.process.poll() is None

    def visualizer(self) -> meshcat.Visualizer:
        """A new `meshcat.Visualizer` connected to this server (closed with the server)."""
        if not self.is_alive():
            raise MeshcatServerError("the Meshcat server is not running (closed or exited)")
        window = _Window(self.zmq_url, self.web_url)
        self._windows.append(window)
        return meshcat.Visualizer(window=window)

    def output(self) -> str:
        """The server's last lines of stderr (connections, errors), for troubleshooting."""
        return "\n".join(self._stderr.tail)

    def close(self) -> None:
        """Close the zmq sockets (linger 0), kill and reap the process, close its pipes."""
        if self._closed:
            return
        self._closed = True
        for window in self._windows:
            window.close()
        self._windows.clear()
        if self.process.poll() is None:
            self.process.kill()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - a kill that did not land
            pass
        for drain in (self._stdout, self._stderr):
            drain.thread.join(2.0)
            drain.pipe.close()
        _OPEN_SERVERS.discard(self)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.is_alive() else "closed"
        return f"MeshcatServer({getattr(self, 'web_url', '?')}, pid {self.process.pid}, {state})"


_SHARED: MeshcatServer | None = None
_SHARED_LOCK = threading.Lock()


def shared_server(host: str | None = None, web_port: int = DEFAULT_WEB_PORT) -> MeshcatServer:
    """The kernel's one Meshcat server, started on first use and reused (another ``host``
    than the running server's replaces it)."""
    global _SHARED
    want = resolve_host(host)
    with _SHARED_LOCK:
        if _SHARED is not None and _SHARED.is_alive() and _SHARED.host == want:
            return _SHARED
        if _SHARED is not None:
            _SHARED.close()
            _SHARED = None
        _SHARED = MeshcatServer(host=want, web_port=web_port)
        return _SHARED


def close_shared_server() -> None:
    """Stop the kernel's shared server if one runs (the next viewer starts a new one)."""
    global _SHARED
    with _SHARED_LOCK:
        if _SHARED is not None:
            _SHARED.close()
            _SHARED = None


@atexit.register
def _close_all() -> None:
    for server in list(_OPEN_SERVERS):
        server.close()
