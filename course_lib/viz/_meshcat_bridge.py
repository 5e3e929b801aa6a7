"""The Meshcat server process, bound to one address (loopback unless asked otherwise).

meshcat 0.3.2's ``zmqserver`` listens on every interface; this script reuses its
``ZMQWebSocketBridge`` and only opens the sockets itself: the web server on ``--host``, the
zmq command socket (which obeys anyone who reaches it) always on 127.0.0.1. Run by path from
`course_lib.viz.meshcat_server`, so it imports only meshcat and tornado. It prints
``zmq_url=...`` and ``web_url=...`` once bound, and exits when its parent process is gone.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
import warnings

warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")

import tornado.ioloop  # noqa: E402
import tornado.websocket  # noqa: E402
import zmq  # noqa: E402
from meshcat.servers.tree import SceneTree  # noqa: E402
from meshcat.servers.zmqserver import ZMQWebSocketBridge  # noqa: E402

ZMQ_HOST = "127.0.0.1"


def first_free_port(bind, start: int, attempts: int):
    """(bind(port), port) for the first port from ``start`` that is not in use; any other
    failure (an address this machine does not have, say) is raised at once."""
    for port in range(start, min(start + attempts, 65536)):
        try:
            return bind(port), port
        except (OSError, zmq.ZMQError) as err:
            if err.errno != errno.EADDRINUSE:
                raise
            print(f"port {port} in use, trying the next one", file=sys.stderr, flush=True)
    raise OSError(errno.EADDRINUSE, f"no free port in [{start}, {start + attempts})")


class BoundBridge(ZMQWebSocketBridge):
    """meshcat's bridge with the web server bound to ``host`` and zmq bound to loopback."""

    def __init__(self, host: str, web_port: int, zmq_port: int, attempts: int):
        # The attributes the parent's handlers use; the parent's __init__ is not called
        # because it is what binds the web server to every interface.
        self.host = host
        self.websocket_pool = set()
        self.app = self.make_app()
        self.ioloop = tornado.ioloop.IOLoop.current()
        (self.zmq_socket, self.zmq_stream, self.zmq_url), _ = first_free_port(
            lambda port: self.setup_zmq(f"tcp://{ZMQ_HOST}:{port}"), zmq_port, attempts)
        _, self.fileserver_port = first_free_port(
            lambda port: self.app.listen(port, address=host), web_port, attempts)
        url_host = "127.0.0.1" if host in ("", "0.0.0.0", "::") else host
        if ":" in url_host:  # an IPv6 literal needs brackets in a URL
            url_host = f"[{url_host}]"
        self.web_url = f"http://{url_host}:{self.fileserver_port}/static/"
        self.tree = SceneTree()

    def forward_to_websockets(self, frames) -> None:
        """Send a command to every browser. meshcat's version raises on a browser that
        hung up a moment ago (before tornado called on_close); the zmq request then never
        gets its reply and the kernel's next command waits forever. Skip those instead."""
        _, _, data = frames
        for websocket in list(self.websocket_pool):
            try:
                websocket.write_message(data, binary=True)
            except tornado.websocket.WebSocketClosedError:
                pass  # its on_close, coming next, takes it out of the pool


def _watch_parent(parent_pid: int) -> None:
    """Stop the server once the process that started it has gone (re-parented)."""
    if os.getppid() != parent_pid:
        tornado.ioloop.IOLoop.current().stop()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Meshcat server bound to one address")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--web-port", type=int, default=7000)
    parser.add_argument("--zmq-port", type=int, default=6000)
    parser.add_argument("--attempts", type=int, default=100)
    parser.add_argument("--parent-pid", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        bridge = BoundBridge(args.host, args.web_port, args.zmq_port, args.attempts)
    except (OSError, zmq.ZMQError) as err:
        print(f"error: cannot serve on {args.host} from port {args.web_port}: {err}",
              file=sys.stderr, flush=True)
        return 1
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    if args.parent_pid:
        tornado.ioloop.PeriodicCallback(lambda: _watch_parent(args.parent_pid), 500).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
