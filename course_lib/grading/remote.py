"""The grader's end of a submission's worker process (see worker.py and wire.py).

``Worker`` starts the process, imports the submission there, and turns each call a test
makes on ``submission`` into a message. It keeps the clock from outside: the code under test
has ``limit`` seconds per test (time spent in the grader's own objects, such as a test's
model or env, is not counted), the import has a limit of its own, and past either the
process is killed (a loop in C code, a loop that swallows every exception or one that stops
timers cannot outlast a kill) and started again for the next test. What the submission prints
is kept per test, its first and last few kB only.
"""

from __future__ import annotations

import builtins
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from course_lib.grading import wire

WORKER_PY = Path(__file__).with_name("worker.py")
KEEP_BYTES = 4096
VERDICTS = (AssertionError,)   # raised by a test's object inside a call: the test fails


class SubmissionError(Exception):
    """The submission's code raised; ``pytest.raises(ValueError)`` still sees a ValueError."""


class GradingFault(Exception):
    """The call did not come back: time limit, the process ended, or a broken message."""


_ERROR_CLASSES: dict[str, type] = {}


def submission_error(name: str, message: str, tb: str) -> SubmissionError:
    base = getattr(builtins, name, None)
    if not (isinstance(base, type) and issubclass(base, Exception)) or name == "AssertionError":
        base = None
    if name not in _ERROR_CLASSES:
        _ERROR_CLASSES[name] = type(name, (SubmissionError, *([base] if base else [])), {})
    where = f"\n\nwhere, in the submission's process:\n{tb[-1500:]}" if tb else ""
    return _ERROR_CLASSES[name](f"{message}{where}")


class Capped:
    """The first and last ``keep`` bytes of a stream, and its length."""

    def __init__(self, keep: int = KEEP_BYTES):
        self.keep, self.head, self.tail, self.total = keep, bytearray(), bytearray(), 0

    def add(self, data: bytes) -> None:
        self.total += len(data)
        room = self.keep - len(self.head)
        if room > 0:
            self.head += data[:room]
            data = data[room:]
        if data:
            self.tail = (self.tail + data)[-self.keep:]

    def text(self) -> str:
        cut = self.total - len(self.head) - len(self.tail)
        middle = f"\n[... {cut} bytes left out ...]\n" if cut > 0 else ""
        return self.head.decode(errors="replace") + middle + self.tail.decode(errors="replace")


def capped(text: str, keep: int = KEEP_BYTES) -> str:
    c = Capped(keep)
    c.add(text.encode(errors="replace"))
    return c.text()


class RemoteObject:
    """Something that lives in the worker: the submission module, a function, an instance."""

    __slots__ = ("_worker", "_id", "_generation", "_label")

    def __init__(self, worker, oid, label):
        self._worker, self._id, self._label = worker, oid, label
        self._generation = worker.generation

    def __getattr__(self, name):
        __tracebackhide__ = True
        if name.startswith("__"):
            raise AttributeError(name)
        value = self._worker.request(("getattr", self._id, name), f"{self._label}.{name}", self)
        if isinstance(value, RemoteObject):
            value._label = f"{self._label}.{name}"
        return value

    def __call__(self, *args, **kwargs):
        __tracebackhide__ = True
        value = self._worker.request(("call", self._id, args, kwargs), f"{self._label}()", self)
        if isinstance(value, RemoteObject):
            value._label = f"{self._label}() result"
        return value

    def __len__(self):
        __tracebackhide__ = True
        return self._worker.request(("len", self._id), f"len({self._label})", self)

    def __bool__(self):
        return True

    def __repr__(self):
        return f"<{self._label} in the submission's process>"


class Worker:
    """One submission's process, restarted after a kill. ``module`` is the submission."""

    def __init__(self, submission: Path, exercises: Path, repo: Path, *, setup_limit: float,
                 preload=()):
        self.submission, self.exercises, self.repo = submission, exercises, repo
        self.setup_limit, self.preload = setup_limit, list(preload)
        self.proc = None
        self.generation = 0
        self.module = RemoteObject(self, 0, "submission")
        self.flags: list[str] = []
        self.broken: str | None = None          # why it cannot be started again
        self.setup_output = Capped()
        self.test, self.faults, self.output = None, [], Capped()
        self.budget = self.limit = 0.0
        self.table = wire.Table()

    # ----- the process -----
    def start(self) -> None:
        """Start the process and import the submission, within ``setup_limit`` seconds."""
        if self.broken:
            raise GradingFault(self.broken)
        to_w, from_g = os.pipe()      # grader -> worker
        from_w, to_g = os.pipe()      # worker -> grader
        rep_r, rep_w = os.pipe()      # refusals, written by the guard
        out_r, out_w = os.pipe()      # the submission's stdout and stderr
        config = {"fd_in": to_w, "fd_out": to_g, "report_fd": rep_w, "preload": self.preload,
                  "submission": str(self.submission), "exercises": str(self.exercises),
                  "repo": str(self.repo)}
        self.proc = subprocess.Popen(
            [sys.executable, "-I", str(WORKER_PY), json.dumps(config)], stdin=subprocess.DEVNULL,
            stdout=out_w, stderr=out_w, pass_fds=(to_w, to_g, rep_w), start_new_session=True,
            cwd=self.repo, env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
        for fd in (to_w, to_g, rep_w, out_w):
            os.close(fd)
        self.fd_out, self.fd_in, self.fd_rep, self.fd_print = from_g, from_w, rep_r, out_r
        for fd in (from_g, from_w, rep_r, out_r):
            os.set_blocking(fd, False)
        self.buffer, self.generation = bytearray(), self.generation + 1
        self.open_reads, self.report_closed = {from_w, rep_r, out_r}, False
        self.output, saved = self.setup_output, self.output
        deadline = time.monotonic() + self.setup_limit
        try:
            reply = self._next_message(deadline, None)
        except TimeoutError:
            self._fail_setup(f"timed out while importing the submission: more than "
                             f"{self.setup_limit:g} s to start Python and import "
                             f"{self.submission.name} (the limit for imports and setup, "
                             "apart from each test's limit)")
        except EOFError:
            self._fail_setup(f"the submission's process ended while importing "
                             f"{self.submission.name} ({self._exit_status()}): os._exit or a "
                             "crash at import")
        finally:
            self.output = saved
        if reply[0] == "err":
            self._fail_setup(f"could not import the submission {self.submission.name}: "
                             f"{reply[1]}: {reply[2]}\n{reply[3][-2000:]}")

    def _fail_setup(self, message: str):
        self.kill()
        self.broken = message
        raise GradingFault(message)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _exit_status(self) -> str:
        code = self.proc.poll() if self.proc else None
        if code is None:
            return "it closed its channel to the grader"
        if code < 0:
            return f"killed by signal {signal.Signals(-code).name}"
        return f"exit status {code}"

    def kill(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait()
        for fd in list(self.open_reads):              # what it wrote before it ended
            self._drain(fd, time.monotonic() + 1.0)
        for fd in (self.fd_out, self.fd_in, self.fd_rep, self.fd_print):
            os.close(fd)
        self.proc = None

    def close(self) -> None:
        self.kill()

    # ----- reading and writing -----
    def _read(self, fd) -> None:
        try:
            chunk = os.read(fd, 1 << 20)
        except BlockingIOError:
            return
        if not chunk:
            self.open_reads.discard(fd)
        elif fd == self.fd_in:
            self.buffer += chunk
        elif fd == self.fd_rep:
            self.flags += [line for line in chunk.decode(errors="replace").splitlines() if line]
        else:
            self.output.add(chunk)

    def _drain(self, fd, until) -> None:
        while fd in self.open_reads and time.monotonic() < until:
            if not select.select([fd], [], [], max(0.0, until - time.monotonic()))[0]:
                return
            self._read(fd)

    def _parse(self):
        if len(self.buffer) < 8:
            return None
        size = int.from_bytes(self.buffer[:8], "little")
        if size > wire.MAX_MESSAGE:
            raise GradingFault(f"the submission sent a message of {size} bytes (more than "
                               f"{wire.MAX_MESSAGE})")
        if len(self.buffer) < 8 + size:
            return None
        data, self.buffer = bytes(self.buffer[8:8 + size]), self.buffer[8 + size:]
        if self.fd_rep not in self.open_reads and not self.report_closed:
            self.report_closed = True       # it goes on talking: it closed the report pipe
            self.flags.append("the submission closed the grader's report channel")
        return wire.SafeUnpickler(data, self._resolve).load()

    def _next_message(self, deadline, outgoing: bytes | None):
        """Write ``outgoing`` (if any), then read until a whole message comes or the deadline
        passes; output and refusals are read meanwhile, so neither side can block the other."""
        out = memoryview(outgoing or b"")
        while True:
            if not out:
                msg = self._parse()
                if msg is not None:
                    return msg
                if self.fd_in not in self.open_reads:
                    raise EOFError
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            r, w, _ = select.select(list(self.open_reads), [self.fd_out] if out else [], [],
                                    left)
            for fd in r:
                self._read(fd)
            if w:
                try:
                    out = out[os.write(self.fd_out, out[:1 << 20]):]
                except BrokenPipeError as err:
                    raise EOFError from err

    # ----- what crosses -----
    def _ref(self, obj):
        if isinstance(obj, RemoteObject):
            if obj._id and obj._generation != self.generation:
                raise GradingFault(f"{obj._label} belonged to a process that was stopped")
            return ("w", obj._id)
        return None if wire.is_grader_data(obj) else ("g", self.table.add(obj))

    def _resolve(self, pid):
        if pid[0] == "w":
            return RemoteObject(self, int(pid[1]), str(pid[2]))
        if pid[0] == "g":
            return self.table.get(pid[1])
        if pid[0] == "t":
            return wire.tensor_from_wire(*pid[1:])
        raise wire.pickle.UnpicklingError(f"unknown reference {pid!r:.80}")

    def _send(self, msg, deadline):
        try:
            payload = wire.dumps(msg, self._ref)
        except (TypeError, AttributeError, wire.pickle.PicklingError) as err:
            if msg[0] != "ok":
                raise
            payload = wire.dumps(("err", "TypeError", f"cannot be sent to the submission: {err}"),
                                 self._ref)
        return self._next_message(deadline, wire.frame(payload))

    # ----- tests and calls -----
    def begin_test(self, name: str, limit: float) -> None:
        self.test, self.faults, self.output = name, [], Capped()
        self.budget = self.limit = limit
        self.table = wire.Table()
        if not self.alive():
            self.start()

    def end_test(self) -> None:
        self.test, self.table = None, wire.Table()

    def request(self, msg, label: str, target):
        """Send one request and serve the worker's calls to our objects until it answers."""
        __tracebackhide__ = True
        if self.faults:
            raise GradingFault(self.faults[0])
        if target._id and target._generation != self.generation:
            raise GradingFault(f"{label}: its process was stopped earlier in this test")
        if not self.alive():
            self._fault(f"the submission's process had ended before the call to {label} "
                        f"({self._exit_status()})")
        start, paused = time.monotonic(), 0.0
        hard_stop = start + 30 * self.budget + 60
        try:
            reply = self._send(msg, start + self.budget)
            while reply[0] not in ("ok", "err"):
                t0 = time.monotonic()
                answer = self._callback(reply)
                paused += time.monotonic() - t0
                deadline = min(start + self.budget + paused, hard_stop)
                reply = self._send(answer, deadline)
        except TimeoutError:
            self._fault(f"timed out: the submission's code ran for more than "
                        f"{self.limit:g} s in this test (in {label}); its process was "
                        "stopped (an endless loop?) and is started again for the next test")
        except EOFError:
            self._fault(f"the submission's process ended during {label} "
                        f"({self._exit_status()}): os._exit, sys.exit in a thread, or a crash")
        except (GradingFault, wire.pickle.UnpicklingError, ValueError, LookupError) as err:
            self._fault(f"{label}: {err}")
        finally:
            self.budget = max(0.0, self.budget - (time.monotonic() - start - paused))
        if reply[0] == "err":
            raise submission_error(reply[1], reply[2], reply[3])
        return reply[1]

    def _fault(self, message: str):
        __tracebackhide__ = True
        self.faults.append(message)
        self.kill()
        raise GradingFault(message)

    def _callback(self, msg):
        """The worker's code called one of our objects (a test's model, env or plan)."""
        try:
            op, gid, *rest = msg
            obj = self.table.get(gid)
            if op == "call":
                value = obj(*rest[0], **rest[1])
            elif op == "getattr" and not str(rest[0]).startswith("_"):
                value = getattr(obj, rest[0])
                if isinstance(value, type(sys)):
                    raise AttributeError(f"{rest[0]} is a module: not reachable from the "
                                         "submission")
            elif op == "len":
                value = len(obj)
            else:
                raise ValueError(f"request {op!r} refused")
            return ("ok", value)
        except VERDICTS as err:
            self.faults.append(f"{type(err).__name__}: {err}")
            return ("err", type(err).__name__, str(err)[:2000])
        except Exception as err:
            return ("err", type(err).__name__, str(err)[:2000])


def put(submission: RemoteObject, *values) -> list[RemoteObject]:
    """Copies of ``values`` kept in the submission's process (to check what a call does to
    its arguments, or whether it keeps them); read them back with ``fetch``."""
    return submission._worker.request(("put", 0, values), "put", submission)


def fetch(remote: RemoteObject):
    """The value of a worker-side object, sent back by value."""
    return remote._worker.request(("fetch", remote._id), f"fetch({remote._label})", remote)
