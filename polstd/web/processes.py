"""``polstd serve --processes N``: N server processes on one port, each listening on a socket of its own.

uvicorn's own workers share one listening socket, and the process that wakes up first accepts every
connection waiting on it: 20 clients that connected together landed all on one process of two in 5 tries of
6, and that process answered all of them while the other idled (the load bench's star pages' p95: 100 ms
with the clients split, 210 ms with them on one process).  Here each process binds its own socket with
``SO_REUSEPORT`` and the kernel spreads the connections over them (on Linux; elsewhere the processes
share one socket, as uvicorn's do).

The supervisor (the process that runs this) starts the processes, restarts one that dies, and stops them
on SIGINT, SIGTERM or SIGHUP; a server process stops when the supervisor dies (kill -9 included).  Each
builds its application with :func:`polstd.web.app_from_environment`, from the settings the supervisor put in
the environment.
"""

from __future__ import annotations

import errno
import logging
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time

from polstd.errors import InputError

log = logging.getLogger("polstd.web")

#: A server process that exits within this many seconds of its start failed to start (its application,
#: the database or the port): the supervisor stops instead of restarting it forever.
STARTUP_S = 10.0
#: How long the supervisor waits for a server process to finish its requests and stop (seconds).
STOP_TIMEOUT_S = 30.0
#: The largest TCP port.
MAX_PORT = 65535
#: What the supervisor stops on.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def socket_per_process() -> bool:
    """Whether each process listens on a socket of its own: Linux's ``SO_REUSEPORT`` spreads the
    connections over the sockets (macOS's gives them all to one)."""
    return sys.platform.startswith("linux") and hasattr(socket, "SO_REUSEPORT")


def check_port_free(host: str, port: int) -> None:
    """InputError (``port``) when something listens on ``host:port`` already, another ``polstd serve``
    included (its processes' sockets would share the port with this server's), or when the port is out of
    range; InputError (``host``) when ``host`` is no address of this machine."""
    if not 0 <= port <= MAX_PORT:
        raise InputError(f"must be 0 to {MAX_PORT}, got {port}", field="port")
    try:
        bound_socket(host, port, shared=False).close()
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise InputError(f"{host}:{port} is in use", field="port") from None
        # not an address of this machine, or a name that does not resolve: the host is what is wrong
        raise InputError(f"{host}:{port} cannot be bound: {exc.strerror}", field="host") from None


def bound_socket(host: str, port: int, *, shared: bool) -> socket.socket:
    """A TCP socket bound to ``host:port`` (``SO_REUSEADDR``: a closed server's connections in TIME_WAIT do
    not hold the port); ``shared``: other processes of this user can bind the port too (``SO_REUSEPORT``).

    Its protocol is named: asyncio turns Nagle's algorithm off (``TCP_NODELAY``) only on the connections of a
    socket made with ``IPPROTO_TCP``, and with it on, every response waited 40 ms for the client's delayed
    acknowledgement."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if shared:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


def _server_process(host: str, port: int, parent_pid: int, shared: socket.socket | None) -> None:
    """A server process: uvicorn on its own socket (or on the ``shared`` one), until SIGTERM."""
    import uvicorn

    from polstd.execution import die_with_parent

    die_with_parent(parent_pid)
    sock = shared if shared is not None else bound_socket(host, port, shared=True)
    config = uvicorn.Config(
        "polstd.web:app_from_environment",
        factory=True,
        access_log=False,
        log_level="warning",
    )
    uvicorn.Server(config).run(sockets=[sock])


class ServerProcesses:
    """The supervisor's view of its server processes: start, watch, stop."""

    def __init__(self, host: str, port: int, processes: int):
        self.host, self.port, self.count = host, port, processes
        self.stopping = threading.Event()
        self._context = multiprocessing.get_context("spawn")  # a forked child would share connections
        self._shared = None if socket_per_process() else _inherited_socket(host, port)
        self._running: list[tuple[multiprocessing.process.BaseProcess, float]] = []

    def _start_one(self):
        process = self._context.Process(
            target=_server_process,
            args=(self.host, self.port, os.getpid(), self._shared),
            name="polstd-server",
        )
        process.start()
        return process, time.monotonic()

    def run(self) -> None:
        """Serve until a stop signal (or a process that fails to start: :class:`InputError`)."""
        previous = {s: signal.signal(s, lambda *_: self.stopping.set()) for s in STOP_SIGNALS}
        try:
            self._running = [self._start_one() for _ in range(self.count)]
            while not self.stopping.wait(0.5):
                self._replace_dead()
        finally:
            self.stop()
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _replace_dead(self) -> None:
        for k, (process, started) in enumerate(self._running):
            if process.is_alive() or self.stopping.is_set():
                continue
            if time.monotonic() - started < STARTUP_S:
                raise InputError(
                    f"a server process stopped as it started (exit code {process.exitcode}): see its "
                    "messages above",
                    field="processes",
                )
            log.warning(
                "server process %s died (exit code %s): starting another", process.pid, process.exitcode
            )
            self._running[k] = self._start_one()

    def stop(self) -> None:
        """SIGTERM to every process (uvicorn finishes the requests it has), SIGKILL after
        :data:`STOP_TIMEOUT_S`."""
        self.stopping.set()
        for process, _ in self._running:
            if process.is_alive():
                process.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for process, _ in self._running:
            process.join(max(deadline - time.monotonic(), 0.1))
            if process.is_alive():
                process.kill()
                process.join()
        if self._shared is not None:
            self._shared.close()


def _inherited_socket(host: str, port: int) -> socket.socket:
    """The one socket every server process listens on where each cannot have its own."""
    sock = bound_socket(host, port, shared=False)
    sock.set_inheritable(True)
    return sock


def serve_processes(host: str, port: int, processes: int) -> None:
    """Run ``processes`` server processes on ``host:port`` until a stop signal (see the module docstring);
    the settings must be in the environment (:meth:`polstd.web.ServiceSettings.to_environment`)."""
    if processes < 1:
        raise InputError(f"must be 1 or more, got {processes}", field="processes")
    check_port_free(host, port)
    ServerProcesses(host, port, processes).run()
