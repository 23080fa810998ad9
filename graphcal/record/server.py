"""The recording server: a line protocol over TCP, one client at a time, every pose on disk before ``ok``.

The protocol (fixed, so that any controller bridge can speak it):

1. The client sends the ``poses.csv`` header line (``q1,...,qn``, plus
   ``fixture``, ``tau1..``, ``dq1..`` as the experiment needs). The server
   answers ``ready N``: N the poses already stored (0 for a new dataset,
   more when it resumes one), or ``error: REASON`` and closes.
2. Then one CSV row per pose; each gets exactly one reply line: ``ok N``
   (N poses stored), ``identified N`` once the live estimate's stop rule
   holds (every free parameter's std below its target), or
   ``error: REASON`` for a row that was not stored (the connection stays
   open). Every ``update_every`` poses the live estimate
   (:class:`~graphcal.estimation.live.LiveEstimator`, GTSAM's ISAM2) is
   updated and printed.
3. When the client closes the connection, the server solves the dataset and
   writes ``OUTDIR/result.json`` and ``OUTDIR/result.md`` (the solve
   contract), then waits for the next client.

A second client while one is connected gets ``error: ...`` and is closed.
SIGINT or SIGTERM: the lines in hand are finished, the result is written,
:meth:`RecordServer.serve` returns. Loopback addresses only, unless
``allow_remote``. SI units.
"""

from __future__ import annotations

import ipaddress
import selectors
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Callable, TextIO

from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.live import LiveEstimator
from graphcal.estimation.solve import solve
from graphcal.io import write_outputs
from graphcal.record.store import PoseStore, RecordError
from graphcal.record.view import LiveView

#: Longest line accepted (bytes): a pose is a few hundred.
MAX_LINE = 65536


def parse_address(text: str, allow_remote: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (port 0: any free one); a host that is not loopback only with ``allow_remote``."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise RecordError(f"--listen {text}: give HOST:PORT, e.g. 127.0.0.1:5005")
    host = host.strip("[]") or "127.0.0.1"
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        if allow_remote:  # a host name: only where other machines are meant
            return host, int(port)
        raise RecordError(f"--listen {text}: '{host}' is not an IP address (or localhost)") from None
    if not loopback and not allow_remote:
        raise RecordError(f"--listen {text}: {host} is not a loopback address; the server accepts other machines "
                          "only when asked (--allow-remote)")
    return host, int(port)


class RecordServer:
    """Serve one recording directory (:class:`~graphcal.record.store.PoseStore`) on ``address``."""

    def __init__(self, store: PoseStore, address: tuple[str, int], log: TextIO | None = None,
                 on_result: Callable[[Path], None] | None = None, live: LiveEstimator | None = None,
                 update_every: int = 50, until: tuple[float, float] | None = None,
                 update_seconds: float | None = None) -> None:
        self.store = store
        self.live = live
        self.update_every = max(int(update_every), 1)
        self.update_seconds = update_seconds
        self._last_time = time.monotonic()
        self.until = until
        self.identified = False
        self._last_update = store.n_poses
        self.log = log if log is not None else sys.stdout
        #: the rich view on a terminal (graphcal.record.view); plain lines otherwise
        self.view = None
        if live is not None and getattr(self.log, "isatty", lambda: False)():
            self.view = LiveView(self.log, until)
        self.on_result = on_result
        self.listener = socket.create_server(address, reuse_port=False)
        self.listener.setblocking(False)
        self.address = self.listener.getsockname()[:2]
        self._stop = threading.Event()
        self._client: socket.socket | None = None
        self._buffer = b""
        self._discarding = False
        self._started = False

    def say(self, text: str) -> None:
        if self.view is not None:
            self.view.say(text)
        else:
            print(text, file=self.log, flush=True)

    def stop(self) -> None:
        """Ask :meth:`serve` to finish the lines in hand and return (thread-safe, signal-safe)."""
        self._stop.set()

    def serve(self, install_signals: bool = True) -> None:
        """Accept clients until :meth:`stop` (or SIGINT/SIGTERM); the result after each client and at the end."""
        previous = {}
        if install_signals and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                previous[signum] = signal.signal(signum, lambda *_: self.stop())
        sel = selectors.DefaultSelector()
        sel.register(self.listener, selectors.EVENT_READ, "listener")
        try:
            while not self._stop.is_set():
                # the client's events first: a client that left frees the seat for one that just arrived
                for key, _ in sorted(sel.select(timeout=0.1), key=lambda kv: kv[0].data == "listener"):
                    if key.data == "listener":
                        self._accept(sel)
                    else:
                        self._read(sel)
            if self._client is not None:  # stopped with a client connected: its complete lines are in
                self._close_client(sel)
        finally:
            sel.close()
            self.listener.close()
            if self.view is not None:
                self.view.stop()
            for signum, handler in previous.items():
                signal.signal(signum, handler)

    def _accept(self, sel: selectors.BaseSelector) -> None:
        try:
            conn, peer = self.listener.accept()
        except BlockingIOError:
            return
        conn.setblocking(True)
        conn.settimeout(10.0)
        if self._client is not None:
            with _quiet():
                conn.sendall(b"error: another client is recording; one at a time\n")
            conn.close()
            self.say(f"refused a second client from {peer[0]}:{peer[1]}")
            return
        self._client, self._buffer, self._started, self._discarding = conn, b"", False, False
        sel.register(conn, selectors.EVENT_READ, "client")
        self.say(f"client {peer[0]}:{peer[1]} connected")

    def _read(self, sel: selectors.BaseSelector) -> None:
        assert self._client is not None
        try:
            data = self._client.recv(65536)
        except OSError:
            data = b""
        if not data:
            if self._buffer.strip():
                self.say(f"the client left mid-line: {len(self._buffer)} bytes not stored")
            self._close_client(sel)
            return
        self._buffer += data
        if self._discarding:  # the rest of an over-long line, already answered
            if b"\n" not in self._buffer:
                self._buffer = b""
                return
            self._buffer = self._buffer.split(b"\n", 1)[1]
            self._discarding = False
        too_long = f"error: a line longer than {MAX_LINE} bytes; not stored"
        while b"\n" in self._buffer and self._client is not None:
            raw, self._buffer = self._buffer.split(b"\n", 1)
            self._reply(self._line(raw) if len(raw) <= MAX_LINE else too_long, sel)
        if len(self._buffer) > MAX_LINE and self._client is not None:
            self._buffer, self._discarding = b"", True  # one reply for the line, whatever its length
            self._reply(too_long, sel)

    def _line(self, raw: bytes) -> str:
        """The reply to one line from the client."""
        try:
            line = raw.decode("utf-8").rstrip("\r")
        except UnicodeDecodeError:
            return "error: not UTF-8 text; not stored"
        if not self._started:
            try:
                self.store.start(line)
            except GraphcalError as exc:
                self._started = None  # refused: close after the reply
                return f"error: {exc}"
            self._started = True
            return f"ready {self.store.n_poses}"
        if not line.strip():
            return "error: an empty line; not stored"
        try:
            n = self.store.append(line)
        except GraphcalError as exc:
            self.say(f"row not stored: {exc}")
            return f"error: {exc}"
        due = n - self._last_update >= self.update_every or (
            self.update_seconds is not None and time.monotonic() - self._last_time >= self.update_seconds)
        if self.live is not None and due:
            self._update_live()
        return f"{'identified' if self.identified else 'ok'} {n}"

    def _update_live(self) -> None:
        """One live update (:class:`~graphcal.estimation.live.LiveEstimator`), its line, the stop rule."""
        assert self.live is not None
        self._last_update = self.store.n_poses
        self._last_time = time.monotonic()
        try:
            estimate = self.live.update()
        except GraphcalError as exc:
            self.say(f"live estimate: {exc}")
            return
        if estimate is None:
            if self.live.last_error:
                self.say(f"live estimate: not determined yet ({self.live.last_error}); it starts again from every pose")
                self.live.last_error = ""
            return
        length, angle = self.until if self.until is not None else (None, None)
        note = ""
        if self.until is not None and not self.identified and estimate.identified(*self.until):
            self.identified = True
            note = (f"identified: every free parameter's std is below {self.until[0] * 1e6:g} um / "
                    f"{self.until[1] * 1e3:g} mrad at {estimate.n_poses} poses")
        if self.view is not None:
            self.view.show(estimate)
        else:
            self.say(estimate.line(length, angle))
        if note:  # a line of its own above a live view, which a short terminal crops from the bottom
            self.say(note)

    def _reply(self, text: str, sel: selectors.BaseSelector) -> None:
        assert self._client is not None
        try:
            self._client.sendall((text + "\n").encode("utf-8"))
        except OSError:
            self._close_client(sel)
            return
        if self._started is None:
            self._close_client(sel, solve_now=False)

    def _close_client(self, sel: selectors.BaseSelector, solve_now: bool = True) -> None:
        assert self._client is not None
        with _quiet():
            sel.unregister(self._client)
        self._client.close()
        self._client = None
        self.say(f"client gone; {self.store.n_poses} poses stored in {self.store.poses_path}")
        if solve_now and self.store.n_poses:
            self.write_result()

    def write_result(self) -> Path | None:
        """Solve the stored dataset and write ``result.json`` and ``result.md`` atomically (None: not solvable)."""
        try:
            dataset = load_dataset(self.store.directory)
            result = solve(dataset)
            if result.status == "rank-deficient":
                raise GraphcalError(result.message)
        except (GraphcalError, RuntimeError) as exc:  # RuntimeError: GTSAM's own exceptions
            self.say(f"no result yet: {exc}")
            return None
        path = self.store.directory / "result.json"
        write_outputs({path: result.json_text(), self.store.directory / "result.md": result.report(fmt="markdown")})
        self.say(f"wrote {path} and result.md: {result.status}, {dataset.n_poses} poses, "
                 f"residual rms {result.residual_rms * 1e6:.2f} um")
        if self.on_result is not None:
            self.on_result(path)
        return path


class _quiet:
    """Ignore OSError (a peer already gone) in a ``with`` block."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, value, tb) -> bool:
        return kind is not None and issubclass(kind, (OSError, KeyError, ValueError))
