"""Talking to a Dask scheduler safely: which addresses are sent in the clear, and why a
connection was refused (TLS, certificates, timeout), in one line that names the address.

The security itself is Dask's own configuration (``distributed.comm.tls.*``,
``require-encryption``; README, "Campaigns on a cluster"): nothing here adds a second mechanism.
"""

from __future__ import annotations

import ipaddress
import re
import socket
import ssl
from collections.abc import Iterator
from urllib.parse import urlsplit

#: Seconds to wait for a Dask scheduler to answer before giving up (``--connect-timeout``).
CONNECT_TIMEOUT_S = 10.0

#: Address schemes Dask sends in the clear, without authenticating either end.
PLAIN_SCHEMES = ("tcp", "ws", "ucx")

_README = 'README, "Campaigns on a cluster"'


class SchedulerConnectionError(ValueError):
    """The Dask scheduler cannot be reached or refused this client (one line naming the address)."""


def scheduler_host(address: str) -> str:
    """The host part of ``scheme://HOST:PORT`` (brackets of an IPv6 literal removed)."""
    return urlsplit(address).hostname or ""


def is_loopback_host(host: str) -> bool:
    """Whether ``host`` (a name or an IP address) can only mean this machine.

    ``localhost``, 127.0.0.0/8 and ``::1`` (also IPv4-mapped) are loopback; a name is if every
    address it resolves to is; a name that does not resolve, and the empty host, are not.

    >>> is_loopback_host("127.0.0.2"), is_loopback_host("::1"), is_loopback_host("10.0.0.1")
    (True, True, False)
    """
    host = host.strip("[]")
    if not host:
        return False
    if host.lower() == "localhost":
        return True
    try:
        addrs = {ipaddress.ip_address(host.split("%")[0])}
    except ValueError:
        try:
            infos = socket.getaddrinfo(host, None)
        except (OSError, UnicodeError):
            return False
        addrs = {ipaddress.ip_address(str(info[4][0]).split("%")[0]) for info in infos}
    return bool(addrs) and all(
        (a.ipv4_mapped or a).is_loopback if isinstance(a, ipaddress.IPv6Address)
        else a.is_loopback
        for a in addrs
    )


def plaintext_risk(address: str) -> str | None:
    """The warning for a scheduler address that is unencrypted and off this machine, else None."""
    scheme = address.partition("://")[0].lower()
    if scheme not in PLAIN_SCHEMES or is_loopback_host(scheduler_host(address)):
        return None
    return (
        f"{address} is neither encrypted nor on this machine: anyone who can reach that port "
        "can run any code on the cluster's workers; unless the network is private and trusted, "
        f"use a tls:// scheduler with certificates ({_README})"
    )


def _chain(err: BaseException) -> Iterator[BaseException]:
    seen: set[int] = set()
    stack = [err]
    while stack:
        e = stack.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        yield e
        stack += [c for c in (e.__cause__, e.__context__) if c is not None]


def _speaks_tls(address: str, timeout_s: float) -> bool | None:
    """Whether the server at ``address`` answers a TLS handshake (``None``: no answer at all)."""
    parts = urlsplit(address)
    if parts.hostname is None or parts.port is None:
        return None
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    # only asks whether the peer speaks TLS; nothing is sent over this connection
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=timeout_s) as raw:
            with ctx.wrap_socket(raw, server_hostname=parts.hostname):
                return True
    except ssl.SSLError as err:
        # an alert is a TLS answer (e.g. "certificate required"); garbage is not
        return "ALERT" in str(err.reason or "").upper()
    except OSError:
        return None


def connection_error_message(address: str, err: BaseException, timeout_s: float) -> str:
    """One line saying why connecting to the scheduler at ``address`` failed.

    TLS refusals (no client certificate, certificates from another CA, a TLS scheduler reached
    with a plain address, encryption required by the configuration) are told apart from an
    unreachable scheduler.
    """
    scheme = address.partition("://")[0].lower()
    text = str(err)
    if isinstance(err, TypeError) and "ssl_context" in text:
        return (
            f"TLS refused: {address} is a TLS address but this client has no TLS certificate; "
            "set distributed.comm.tls.ca-file, .client.cert and .client.key in the Dask "
            f"configuration ({_README})"
        )
    if isinstance(err, RuntimeError) and "encryption required" in text:
        return (
            f"TLS refused: the Dask configuration requires encryption "
            f"(distributed.comm.require-encryption) and {address} is not a tls:// address"
        )
    ssl_err = next((e for e in _chain(err) if isinstance(e, ssl.SSLError)), None)
    if ssl_err is not None:
        detail = getattr(ssl_err, "verify_message", None) or ssl_err.strerror or ssl_err
        detail = re.sub(r"\s*\(_ssl\.c:\d+\)", "", str(detail))
        return (
            f"TLS refused: the Dask scheduler at {address} and this client do not accept each "
            f"other's certificates ({detail}); use certificates signed by the cluster's CA "
            f"({_README})"
        )
    timed_out = "timed out" in text.lower() or any(isinstance(e, TimeoutError) for e in _chain(err))
    speaks = None if timed_out else _speaks_tls(address, min(timeout_s, 5.0))
    if speaks and scheme != "tls":
        return (
            f"TLS refused: the Dask scheduler at {address} only accepts TLS; use its tls:// "
            f"address with the cluster's certificates ({_README})"
        )
    if speaks is False and scheme == "tls":
        return (
            f"cannot connect to the Dask scheduler at {address}: it does not answer TLS (is it "
            "started with --protocol tls?)"
        )
    if timed_out:
        root = err
        for _ in range(10):
            if root.__cause__ is None:
                break
            root = root.__cause__
        reason = "no answer" if root is err or not str(root) else str(root)
        return (
            f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s "
            f"(--connect-timeout): {reason}"
        )
    return f"cannot connect to the Dask scheduler at {address}: {type(err).__name__}: {text}"


def one_line(text: str) -> str:
    return " ".join(text.split())
