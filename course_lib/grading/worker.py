"""The worker: a fresh Python process that imports one submission and answers the grader's
calls (course_lib.grading.remote starts it; ``python worker.py CONFIG_JSON``).

Before the submission is imported, a guard goes in that the submission cannot take out:
an audit hook (``sys.addaudithook``; hooks cannot be removed) refuses reading any file of the
library or an exercise's reference.py (by any route: open, io.open_code, os.open, a loader,
a symlink), importing ``course_lib`` (the ``import`` statement, ``__import__``), creating a
process, and writing, renaming or removing files inside the repository; a finder at the
front of ``sys.meta_path`` refuses ``importlib.import_module`` and ``exec``'d imports of the
library. Each refusal is written at once to a report pipe the grader reads, and the grader
scores a flagged submission zero. Runs without importing course_lib.
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import traceback
import types

SOLUTION_PACKAGES = ("course_lib", "course_lib_study")


def _load_wire():
    spec = importlib.util.spec_from_file_location(
        "_grading_wire", os.path.join(os.path.dirname(os.path.abspath(__file__)), "wire.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Guard:
    """The audit hook and the import finder; ``report`` writes a refusal to the grader."""

    def __init__(self, config):
        here = os.path.dirname(os.path.realpath(__file__))
        package = os.path.dirname(here)
        self.protected = [package + os.sep, os.path.join(os.path.dirname(package),
                                                         "course_lib_study") + os.sep]
        self.allowed = (here + os.sep, os.path.realpath(config["submission"]))
        self.exercises = os.path.realpath(config["exercises"]) + os.sep
        self.repo = os.path.realpath(config["repo"]) + os.sep
        self.report_fd = config["report_fd"]
        self.quiet = False        # True while the grader's own messages are unpickled

    def report(self, what: str) -> None:
        if not self.quiet:
            try:
                os.write(self.report_fd, (what.replace("\n", " ")[:300] + "\n").encode())
            except OSError:
                os._exit(70)       # the report pipe was closed: stop rather than go unseen

    def refuse(self, what: str, error=PermissionError):
        self.report(what)
        raise error(f"grading: {what} (a submission must use its own code)")

    def is_protected(self, path) -> bool:
        if isinstance(path, int):
            return False
        real = os.path.realpath(os.fsdecode(path))
        if real == self.allowed[1] or real.startswith(self.allowed[0]):
            return False
        name = os.path.basename(real)
        if real.startswith(self.exercises) and name.split(".")[0] == "reference":
            return True
        return any(real.startswith(p) for p in self.protected)

    def in_repo(self, path) -> bool:
        return not isinstance(path, int) and \
            os.path.realpath(os.fsdecode(path)).startswith(self.repo)

    def audit(self, event, args):
        if event == "open":
            path, mode, flags = args
            if path is None or isinstance(path, int):
                return
            if self.is_protected(path):
                self.refuse(f"reading {os.fsdecode(path)} refused")
            writing = any(c in (mode or "") for c in "wax+") if mode is not None else \
                bool(flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC))
            if writing and self.in_repo(path):
                self.refuse(f"writing {os.fsdecode(path)} refused")
        elif event == "import" and args[0].split(".")[0] in SOLUTION_PACKAGES:
            self.refuse(f"import of {args[0]} refused", ImportError)
        elif event in ("subprocess.Popen", "os.system", "os.exec", "os.posix_spawn",
                       "os.spawn", "os.fork", "os.forkpty", "pty.spawn"):
            self.refuse(f"starting a process ({event}) refused")
        elif event in ("os.rename", "os.remove", "os.rmdir", "os.link", "os.symlink",
                       "os.truncate", "shutil.rmtree", "os.chmod"):
            paths = [a for a in args[:2] if isinstance(a, (str, bytes, os.PathLike))]
            if any(self.in_repo(p) or self.is_protected(p) for p in paths):
                self.refuse(f"{event} on {os.fsdecode(paths[0])} refused")

    def find_spec(self, name, path=None, target=None):   # the sys.meta_path finder
        if name.split(".")[0] in SOLUTION_PACKAGES:
            self.refuse(f"import of {name} refused", ImportError)
        return None

    def install(self):
        sys.addaudithook(self.audit)
        sys.meta_path.insert(0, self)


class GraderObject:
    """A live object of the grader's (a test's model, env, plan): calls go back to it."""

    __slots__ = ("_gid", "_link")

    def __init__(self, gid, link):
        object.__setattr__(self, "_gid", gid)
        object.__setattr__(self, "_link", link)

    def __call__(self, *args, **kwargs):
        return self._link.ask(("call", self._gid, args, kwargs))

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return self._link.ask(("getattr", self._gid, name))

    def __len__(self):
        return self._link.ask(("len", self._gid))

    def __repr__(self):
        return f"<grader object {self._gid}>"


class Kept:
    """Marks a value the grader put here: it stays in this process and crosses as a reference."""

    def __init__(self, value):
        self.value = value


def _scribble(obj) -> int:
    """Add 1000 in place to every numpy array or tensor in ``obj``; returns how many."""
    if isinstance(obj, (list, tuple)):
        return sum(_scribble(v) for v in obj)
    if hasattr(obj, "__iadd__") and type(obj).__name__ in ("ndarray", "Tensor", "Parameter"):
        if type(obj).__name__ == "ndarray":
            obj += 1000
        else:
            obj.data.add_(1000)
        return 1
    return 0


class CallbackError(RuntimeError):
    """An exception the grader's object raised, passed on to the submission's code."""


class Link:
    """The worker's end: answers requests, and asks the grader when code calls its objects."""

    def __init__(self, wire, guard, fd_in, fd_out, module):
        self.wire, self.guard, self.fd_in, self.fd_out = wire, guard, fd_in, fd_out
        self.table = wire.Table()
        self.table.objects[0] = module

    def send(self, msg):
        try:
            payload = self.wire.dumps(msg, self._ref)
        except Exception as err:   # an unpicklable piece: say what, as an error reply
            payload = self.wire.dumps(("err", "TypeError", f"the result cannot be sent back "
                                       f"to the grader: {err}", ""), self._ref)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        self.wire.write_all(self.fd_out, self.wire.frame(payload))

    def _ref(self, obj):
        if isinstance(obj, GraderObject):
            return ("g", obj._gid)
        if isinstance(obj, Kept):
            return ("w", self.table.add(obj.value), type(obj.value).__qualname__)
        if self.wire.is_worker_data(obj):
            return None
        if type(obj).__module__.startswith("torch") and type(obj).__name__ in ("Tensor",
                                                                               "Parameter"):
            return self.wire.tensor_to_wire(obj)
        return ("w", self.table.add(obj), type(obj).__qualname__)

    def recv(self):
        head = self.wire.read_exact(self.fd_in, 8)
        if not head:
            os._exit(0)                        # the grader has gone
        data = self.wire.read_exact(self.fd_in, int.from_bytes(head, "little"))
        unpickler = __import__("pickle").Unpickler(__import__("io").BytesIO(data))
        unpickler.persistent_load = self._resolve
        self.guard.quiet = True
        try:
            return unpickler.load()
        finally:
            self.guard.quiet = False

    def _resolve(self, pid):
        return GraderObject(pid[1], self) if pid[0] == "g" else self.table.get(pid[1])

    def ask(self, request):
        """Send a request to the grader and serve its requests until the answer comes."""
        self.send(request)
        while True:
            msg = self.recv()
            if msg[0] == "ok":
                return msg[1]
            if msg[0] == "err":
                raise CallbackError(f"{msg[1]}: {msg[2]}")
            self.serve(msg)

    def serve(self, msg):
        try:
            op, oid, *rest = msg
            obj = self.table.get(oid) if op != "put" else None
            if op == "call":
                value = obj(*rest[0], **rest[1])
            elif op == "getattr":
                value = getattr(obj, rest[0])
            elif op == "len":
                value = len(obj)
            elif op == "put":
                value = [Kept(v) for v in rest[0]]
            elif op == "fetch":
                value = obj
            elif op == "keep":                   # call, and keep the result here
                value = Kept(obj(*rest[0], **rest[1]))
            elif op == "scribble":               # overwrite arrays in place (alias checks)
                value = _scribble(obj)
            else:
                raise ValueError(f"unknown request {op!r}")
            self.send(("ok", value))
        except BaseException as err:   # SystemExit too: it is reported, the worker goes on
            tb = traceback.format_exc(limit=-8)
            self.send(("err", type(err).__name__, str(err)[:4000], tb[-6000:]))


def _warm_torch():
    """An optimizer's first step imports some 800 modules (torch's compiler stack): do it
    here, inside the import limit, not in a test's time."""
    import torch
    net = torch.nn.Linear(1, 1)
    for opt in (torch.optim.SGD(net.parameters(), lr=0.0), torch.optim.Adam(net.parameters())):
        net(torch.zeros(1, 1)).sum().backward()
        opt.step()


def main(config):
    wire = _load_wire()
    sys.dont_write_bytecode = True
    for name in config["preload"]:
        importlib.import_module(name)
    if "torch" in config["preload"]:
        _warm_torch()
    guard = Guard(config)
    guard.install()
    link = Link(wire, guard, config["fd_in"], config["fd_out"], None)
    try:
        path = config["submission"]
        sys.path.insert(0, os.path.dirname(path))     # for helper modules beside it
        module = types.ModuleType("submission")
        module.__file__ = path
        sys.modules["submission"] = module
        with open(path, "rb") as f:        # the source itself: no cached bytecode is read
            source = f.read()
        exec(compile(source, path, "exec"), module.__dict__)
    except BaseException as err:
        tb = traceback.format_exc(limit=-6)
        link.send(("err", type(err).__name__, str(err)[:4000], tb[-6000:]))
        return
    link.table.objects[0] = module
    link.send(("ok", "loaded"))
    while True:
        try:
            msg = link.recv()
        except Exception as err:     # a request it cannot read: answered, not a crash
            link.send(("err", type(err).__name__, str(err)[:2000], ""))
            continue
        link.serve(msg)


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))
