"""The recording server: a line protocol over TCP, one client at a time, every pose on disk before ``ok``.

The protocol (fixed, so that any controller bridge can speak it):

1. The client sends the ``poses.csv`` header line (``q1,...,qn``, plus
   ``fixture``, ``e1..`` (a ``[positioner]``'s readings), ``tau1..``,
   ``dq1..`` as the experiment needs). The server
   answers ``ready N``: N the poses already stored (0 for a new dataset,
   more when it resumes one), or ``error: REASON`` and closes.
2. Then one CSV row per pose; each gets exactly one reply line: ``ok N``
   (N poses stored), ``identified N`` once the live estimate's stop rule
   holds (every free parameter's std below its target), or
   ``error: REASON`` for a row that was not stored (the connection stays
   open). Every ``update_every`` poses the live estimate
   (:class:`~graphcal.estimation.live.LiveEstimator`: an update evaluates the new poses, every pose
   only now and then) is
   updated and printed.
3. When the client closes the connection, the server solves the dataset and
   writes ``OUTDIR/result.json`` and ``OUTDIR/result.md`` (the solve
   contract), then waits for the next client.

A second client while one is connected gets ``error: ...`` and is closed; a
client that sends nothing for ``idle_timeout`` seconds gets ``error: ...``
and is closed, and TCP keepalive finds a peer that lost power sooner, so
the seat is free for a bridge that reconnects. A result that cannot be
written is said and the server serves on. Control characters from the
network are escaped in the log and in the replies. SIGINT or SIGTERM: the
lines in hand are finished, the result is written,
:meth:`RecordServer.serve` returns. Loopback addresses only, unless
``allow_remote``: the protocol is plaintext and unauthenticated, so anyone
who reaches the port can add poses. SI units.
"""

from __future__ import annotations

import ipaddress
import math
import os
import selectors
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Callable, TextIO

from graphcal.data.dataset import load_dataset
from graphcal.data.tables import shown
from graphcal.errors import GraphcalError, param
from graphcal.estimation.live import LiveEstimator
from graphcal.estimation.solve import solve
from graphcal.io import write_outputs
from graphcal.record.client import format_address
from graphcal.record.options import IDLE_TIMEOUT, UPDATE_EVERY
from graphcal.record.store import RESULTS, PoseStore, RecordError
from graphcal.record.view import LiveView

#: Longest line accepted (bytes): a pose is a few hundred.
MAX_LINE = 65536
#: TCP keepalive: first probe after this many idle seconds, then every KEEPALIVE_INTERVAL s, KEEPALIVE_COUNT
#: unanswered probes close the connection (a peer that lost power is found in about a minute).
KEEPALIVE_IDLE, KEEPALIVE_INTERVAL, KEEPALIVE_COUNT = 30, 10, 3


def parse_address(text: str, allow_remote: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` or ``[IPV6]:PORT`` (port 0: any free one); a host that is not loopback only with
    ``allow_remote``."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise RecordError(f"{param('listen')} {shown(text)}: give HOST:PORT, e.g. 127.0.0.1:5005 or [::1]:5005")
    host = host.strip("[]") or "127.0.0.1"
    try:
        loopback = is_loopback(host)
    except ValueError:
        if allow_remote:  # a host name: only where other machines are meant
            return host, int(port)
        raise RecordError(f"{param('listen')} {shown(text)}: '{shown(host)}' is not an IP address "
                          "(or localhost)") from None
    if not loopback and not allow_remote:
        raise RecordError(f"{param('listen')} {shown(text)}: {host} is not a loopback address; the server accepts "
                          f"other machines only when asked ({param('allow_remote')})")
    return host, int(port)


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an IP address or ``localhost``) is this machine only; ValueError for a host name."""
    return host == "localhost" or ipaddress.ip_address(host).is_loopback


def listen(address: tuple[str, int]) -> socket.socket:
    """A listening socket on ``address`` (IPv4, IPv6 or a host name); RecordError when it cannot be bound (a port
    in use, an address not on this machine)."""
    host, port = address
    where = format_address(host, port)
    try:
        family, _, _, _, sockaddr = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                       flags=socket.AI_PASSIVE)[0]
    except (socket.gaierror, UnicodeError) as exc:
        raise RecordError(f"cannot listen on {shown(where)}: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        return socket.create_server(sockaddr, family=family)
    except OSError as exc:
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        raise RecordError(f"cannot listen on {where}: {reason}") from None


def _escaped(text: str) -> str:
    """``text`` with control characters escaped: bytes from the network never reach a terminal raw."""
    return shown(text, None)


def check_options(update_every: int = UPDATE_EVERY, update_seconds: float | None = None,
                  idle_timeout: float = IDLE_TIMEOUT,
                  **_: object) -> None:
    """Refuse a live-update interval or an idle timeout the server cannot keep, naming the parameter."""
    if isinstance(update_every, bool) or not isinstance(update_every, int) or update_every < 1:
        raise RecordError(f"update_every must be a whole number of poses, 1 or more; got {update_every!r}")
    if update_seconds is not None and not (math.isfinite(update_seconds) and update_seconds >= 0):
        raise RecordError(f"update_seconds must be zero or a positive number of seconds; got {update_seconds!r}")
    if not (math.isfinite(idle_timeout) and idle_timeout > 0):
        raise RecordError(f"idle_timeout must be a positive number of seconds; got {idle_timeout!r}")


class RecordServer:
    """Serve one recording directory (:class:`~graphcal.record.store.PoseStore`) on ``address``."""

    def __init__(self, store: PoseStore, address: tuple[str, int] | socket.socket, log: TextIO | None = None,
                 on_result: Callable[[Path], None] | None = None, live: LiveEstimator | None = None,
                 update_every: int = UPDATE_EVERY, until: tuple[float, float] | None = None,
                 update_seconds: float | None = None, idle_timeout: float = IDLE_TIMEOUT) -> None:
        check_options(update_every=update_every, update_seconds=update_seconds, idle_timeout=idle_timeout)
        self.store = store
        self.live = live
        if live is not None and store.n_poses:  # a resumed recording: the poses stored before
            live.add(**store.stored_poses)
        self.update_every = update_every
        self.update_seconds = update_seconds
        self.idle_timeout = float(idle_timeout)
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
        self.listener = address if isinstance(address, socket.socket) else listen(address)
        self.listener.setblocking(False)
        self.address = self.listener.getsockname()[:2]
        self._stop = threading.Event()
        self._client: socket.socket | None = None
        self._buffer = b""
        self._discarding = False
        self._started: bool | None = False
        self._heard = time.monotonic()
        #: the pose count of the last result written (a client that stored nothing new is not solved again)
        self._solved = -1

    def say(self, text: str) -> None:
        """One line in the log (control characters escaped)."""
        text = _escaped(text)
        if self.view is not None:
            self.view.say(text)
        else:
            print(text, file=self.log, flush=True)

    def stop(self) -> None:
        """Ask :meth:`serve` to finish the lines in hand and return (thread-safe, signal-safe)."""
        self._stop.set()

    def serve(self, install_signals: bool = True, announce: tuple[str, ...] = ()) -> None:
        """Accept clients until :meth:`stop` (or SIGINT/SIGTERM); the result after each client and at the end.

        ``announce``: lines said once SIGINT and SIGTERM are handled (a "listening on" line a supervisor waits
        for: a signal sent after it stops the server cleanly).
        """
        previous = {}
        if install_signals and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                previous[signum] = signal.signal(signum, lambda *_: self.stop())
        sel = selectors.DefaultSelector()
        sel.register(self.listener, selectors.EVENT_READ, "listener")
        try:
            for line in announce:
                self.say(line)
            while not self._stop.is_set():
                # the client's events first: a client that left frees the seat for one that just arrived
                for key, _ in sorted(sel.select(timeout=0.1), key=lambda kv: kv[0].data == "listener"):
                    if key.data == "listener":
                        self._accept(sel)
                    else:
                        self._read(sel)
                if self._client is not None and time.monotonic() - self._heard > self.idle_timeout:
                    self._reply(f"error: nothing received for {self.idle_timeout:g} s; closed (connect again: the "
                                "recording resumes)", sel)
                    if self._client is not None:
                        self.say(f"closed a client that sent nothing for {self.idle_timeout:g} s")
                        self._close_client(sel)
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
        _keepalive(conn)
        if self._client is not None:
            with _quiet():
                conn.sendall(b"error: another client is recording; one at a time\n")
            conn.close()
            self.say(f"refused a second client from {format_address(*peer[:2])}")
            return
        self._client, self._buffer, self._started, self._discarding = conn, b"", False, False
        self._heard = time.monotonic()
        sel.register(conn, selectors.EVENT_READ, "client")
        self.say(f"client {format_address(*peer[:2])} connected")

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
        self._heard = time.monotonic()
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
        if self.live is not None:
            self.live.add(**self.store.last_pose)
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
            self._client.sendall((_escaped(text) + "\n").encode("utf-8"))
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
        if solve_now and self.store.n_poses and self.store.n_poses != self._solved:
            self.write_result()

    def write_result(self) -> Path | None:
        """Solve the stored dataset and write ``result.json`` and ``result.md`` atomically (None: not solvable, or
        not written: said in the log, and the server serves on)."""
        try:
            dataset = load_dataset(self.store.directory)
            result = solve(dataset)
            if not result.status.ok:
                raise GraphcalError(result.message)
        except (GraphcalError, RuntimeError) as exc:  # RuntimeError: GTSAM's own exceptions
            self.say(f"no result yet: {exc}")
            return None
        path = self.store.directory / RESULTS[0]
        try:
            write_outputs({path: result.json_text(), self.store.directory / RESULTS[1]: result.report(fmt="markdown")})
        except (GraphcalError, OSError) as exc:  # a full disk, a directory in the way: the recording goes on
            self.say(f"result not written: {exc}; the poses are stored, the next client's end tries again")
            return None
        self._solved = dataset.n_poses
        self.say(f"wrote {path} and result.md: {result.status}, {dataset.n_poses} poses, "
                 f"residual rms {result.residual_rms * 1e6:.2f} um")
        if self.on_result is not None:
            self.on_result(path)
        return path


def _keepalive(conn: socket.socket) -> None:
    """TCP keepalive on a client's connection (the probe timings where the platform has them)."""
    with _quiet():
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        for name, value in (("TCP_KEEPIDLE", KEEPALIVE_IDLE), ("TCP_KEEPINTVL", KEEPALIVE_INTERVAL),
                            ("TCP_KEEPCNT", KEEPALIVE_COUNT)):
            if hasattr(socket, name):
                conn.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)


def live_estimator(store: PoseStore, **options) -> LiveEstimator:
    """The live estimator of ``store``'s recording (its experiment; the server hands it every pose stored)."""
    return LiveEstimator(store.experiment, path=store.directory, **options)


def open_recording(outdir: Path | str, experiment: Path | str, address: tuple[str, int], *, live: bool = True,
                   **options) -> RecordServer:
    """The server of ``graphcal record``: bind ``address`` first (a port in use or an address not on this machine
    is refused before ``outdir`` is touched), then open the store (:meth:`PoseStore.open`) and the live estimator;
    ``options`` go to :class:`RecordServer`. The caller calls :meth:`RecordServer.serve`."""
    check_options(**options)
    listener = listen(address)
    try:
        store = PoseStore.open(outdir, experiment)
        return RecordServer(store, listener, live=live_estimator(store) if live else None, **options)
    except BaseException:
        listener.close()
        raise


class _quiet:
    """Ignore OSError (a peer already gone) in a ``with`` block."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, value, tb) -> bool:
        return kind is not None and issubclass(kind, (OSError, KeyError, ValueError))
