"""The live view: a Foxglove WebSocket server, and the clock that paces a run to it."""

from __future__ import annotations

import math
import time
from typing import Any

from omnifault.logs.cdr import stamp_ns

DEFAULT_PORT = 8765


class LiveServerError(OSError):
    """The WebSocket server could not start (the port is in use, the address is not local)."""


def check_speed(speed: float) -> float:
    """``speed`` as a float > 0 (``ValueError`` otherwise)."""
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not math.isfinite(speed) \
            or speed <= 0:  # fmt: skip
        raise ValueError(f"speed must be a finite number > 0, got {speed!r}")
    return float(speed)


def check_port(port: int, allow_any: bool = True) -> int:
    """``port`` in 1..65535 (0, any free port, when ``allow_any``); ``ValueError`` otherwise."""
    low = 0 if allow_any else 1
    if isinstance(port, bool) or not isinstance(port, int) or not low <= port <= 65535:
        raise ValueError(f"port must be an integer in {low}..65535, got {port!r}")
    return port


class LiveServer:
    """A Foxglove WebSocket server that :class:`~omnifault.logs.RunLogger` publishes to.

    Runs logged to it are paced: the message of time ``t`` leaves ``t / speed`` seconds of wall
    time after the first message of its run, and the server's clock (Foxglove's *time*
    capability) follows the run's time. Each new run starts a new session, so a connected
    Foxglove clears what it showed.

    Parameters
    ----------
    port : int
        TCP port (default 8765; 0 picks a free one, see :attr:`port`).
    host : str
        Address to listen on (loopback by default).
    speed : float
        Run time per wall time (> 0): 1 is real time, 2 twice as fast.
    name : str
        Server name shown by Foxglove.

    Raises
    ------
    LiveServerError
        The server could not listen (port in use).
    """

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        host: str = "127.0.0.1",
        speed: float = 1.0,
        name: str = "omnifault",
    ) -> None:
        import foxglove
        from foxglove.websocket import Capability

        self.speed = check_speed(speed)
        port = check_port(port)
        self.context = foxglove.Context()
        try:
            self._server: Any = foxglove.start_server(
                name=name, host=host, port=port, capabilities=[Capability.Time],
                context=self.context,
            )
        except RuntimeError as err:
            reason = str(err).removeprefix("FoxgloveError: ")
            msg = f"cannot serve the live view on {host}:{port}: {reason}"
            raise LiveServerError(msg) from None
        self.host = host
        self._runs = 0
        self._wall0: float | None = None

    @property
    def port(self) -> int:
        """The port listened on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://HOST:PORT``, what Foxglove connects to."""
        return f"ws://{self.host}:{self.port}"

    def begin_run(self) -> None:
        """A new run: restart the pacing clock (and the clients' session after the first)."""
        if self._runs:
            self._server.clear_session()
        self._runs += 1
        self._wall0 = None

    def pace(self, t: float) -> None:
        """Wait until run time ``t`` [s] is due, then set the clients' clock to it."""
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0 = now - t / self.speed
        wait = self._wall0 + t / self.speed - now
        if wait > 0:
            time.sleep(wait)
        self._server.broadcast_time(stamp_ns(t))

    def stop(self) -> None:
        """Stop serving (idempotent)."""
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
