"""Whether the studio can serve on a `--host`: an address of this machine, or a name resolving to one, decided quickly.

Asked before anything starts, so a typo is one line (exit 2) within seconds rather than a server that never
comes up. Nothing is sent anywhere: a name is resolved (the system's resolver, bounded by `RESOLVE_TIMEOUT_S`)
and each address is tried by binding a socket to it, which fails at once for an address of another machine.
"""

from __future__ import annotations

import errno
import ipaddress
import socket
import threading
from typing import Callable

RESOLVE_TIMEOUT_S = 3.0
"""How long a host name may take to resolve before it is refused, s."""

Resolver = Callable[..., list]
"""`socket.getaddrinfo`'s signature (a test passes a slow or failing one)."""


def host_problem(host: str, resolve: Resolver | None = None, timeout_s: float = RESOLVE_TIMEOUT_S) -> str | None:
    """Why the studio cannot serve on `host`, in one line for people, or None when it can."""
    name = host.strip()
    if name.startswith("[") and name.endswith("]"):
        name = name[1:-1]
    if not name:
        return "--host is empty: give an address of this machine, e.g. 127.0.0.1"
    addresses, problem = _addresses(name, resolve or socket.getaddrinfo, timeout_s)
    if problem:
        return problem
    failures = []
    for family, address in addresses:
        failure = _bind_failure(family, address)
        if failure is None:
            return None
        failures.append(failure)
    if all(code == errno.EADDRNOTAVAIL for code, _ in failures):
        shown = host if {a for _, a in addresses} == {name} else f"{host} ({', '.join(a for _, a in addresses)})"
        return f"cannot serve on {shown}: it is not an address of this machine"
    return f"cannot serve on {host}: {failures[0][1]}"


def _addresses(name: str, resolve: Resolver, timeout_s: float) -> tuple[list[tuple[int, str]], str | None]:
    """The (family, address) pairs `name` stands for, or a one-line reason it stands for none."""
    try:
        ip = ipaddress.ip_address(name)
        return [(socket.AF_INET6 if ip.version == 6 else socket.AF_INET, str(ip))], None
    except ValueError:
        pass
    if all(c.isdigit() or c == "." for c in name):
        # numbers that are no IPv4 address (999.1.1.1): a resolver would ask the network for them as a name
        return [], f"--host {name} is not an IP address (each of the four numbers is 0 to 255)"
    found: list = []
    failed: list[BaseException] = []

    def lookup() -> None:
        try:
            found.extend(resolve(name, None, 0, socket.SOCK_STREAM))
        except (OSError, UnicodeError) as exc:
            failed.append(exc)

    # a daemon thread: a resolver that never answers must not keep the process from exiting
    worker = threading.Thread(target=lookup, name="studio-resolve-host", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        return [], f"--host {name}: the name did not resolve within {timeout_s:g} s"
    if failed or not found:
        detail = f" ({failed[0]})" if failed else ""
        return [], f"--host {name}: no such host name{detail}"
    pairs = []
    for family, _type, _proto, _canon, sockaddr in found:
        if family in (socket.AF_INET, socket.AF_INET6) and (family, sockaddr[0]) not in pairs:
            pairs.append((family, sockaddr[0]))
    if not pairs:
        return [], f"--host {name}: the name has no IP address"
    return pairs, None


def _bind_failure(family: int, address: str) -> tuple[int, str] | None:
    """(errno, text) when a socket cannot be bound to `address` (any free port), None when it can."""
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind((address, 0))
    except OSError as exc:
        return exc.errno or 0, exc.strerror or str(exc)
    return None
