"""Check a dask.distributed scheduler address before a study hands its members to it.

``distributed.Client("tcp://127.0.0.1:1")`` retries for its whole connect timeout (30 s)
and then raises a bare OSError; ``Client("foo://x")`` waits 60 s for nothing. A study
asks first: the scheme must be one dask can speak over a network, and the address must
accept a TCP connection within a few seconds. An in-process address (``inproc://``) is
taken only if a scheduler of this very process listens there (a
``LocalCluster(processes=False)``): no other process can reach it
(``Client("inproc://...")`` from the command line waited 60 s, then failed with an
unpacking error). Each refusal is one ValueError line.
"""

from __future__ import annotations

import socket
from typing import Any
from urllib.parse import urlsplit

__all__ = ["LOCAL_SCHEDULERS", "check_scheduler"]

#: Local dask schedulers, by name.
LOCAL_SCHEDULERS = ("threads", "processes", "synchronous")
#: Schemes dask.distributed speaks over a network (host:port), and in-process ones
#: (refused as addresses: see the module's docstring).
_NETWORK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_LOCAL_SCHEMES = ("inproc",)
#: Seconds a study waits for a scheduler to accept a connection.
CONNECT_TIMEOUT = 5.0

_USE = ("use threads, processes, synchronous or the address of a running "
        "dask.distributed scheduler, e.g. tcp://HOST:8786")


def check_scheduler(scheduler: Any, *, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ValueError (one line) unless ``scheduler`` names something a study can use.

    Parameters
    ----------
    scheduler : str or distributed.Client
        A local scheduler name, an address ``SCHEME://HOST:PORT``, the ``inproc://``
        address of a scheduler in this process, or a Client (taken as it is).
    timeout : float
        Seconds to wait for a network address to accept a TCP connection.

    Examples
    --------
    >>> check_scheduler("threads")
    >>> check_scheduler("foo://127.0.0.1:8786")
    Traceback (most recent call last):
    ...
    ValueError: scheduler 'foo://127.0.0.1:8786': scheme 'foo' is not one dask.distributed \
speaks (tcp, tls, ws, wss, ucx, inproc); use threads, processes, synchronous or the address \
of a running dask.distributed scheduler, e.g. tcp://HOST:8786.
    """
    if not isinstance(scheduler, str):
        return  # a Client: connected already
    if scheduler in LOCAL_SCHEDULERS:
        return
    if "://" not in scheduler:
        raise ValueError(f"scheduler {scheduler!r} is not known; {_USE}.")
    scheme = scheduler.split("://", 1)[0].lower()
    if scheme in _LOCAL_SCHEMES:
        if not _listens_in_this_process(scheduler.split("://", 1)[1]):
            raise ValueError(
                f"scheduler {scheduler!r} is an in-process address, and no scheduler of "
                "this process listens there (only the process holding an in-process "
                "scheduler can use it); in Python pass the distributed.Client itself "
                "(run_study(..., scheduler=client)), else give tcp://HOST:PORT."
            )
        return
    if scheme not in _NETWORK_SCHEMES:
        known = ", ".join((*_NETWORK_SCHEMES, *_LOCAL_SCHEMES))
        raise ValueError(
            f"scheduler {scheduler!r}: scheme {scheme!r} is not one dask.distributed speaks "
            f"({known}); {_USE}."
        )
    try:
        parts = urlsplit(scheduler)
        host, port = parts.hostname, parts.port
    except ValueError:  # a port that is not a number, or out of range
        host, port = None, None
    if not host or port is None:
        raise ValueError(
            f"scheduler {scheduler!r} does not name a host and a port; give e.g. "
            f"{scheme}://HOST:8786."
        )
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise ValueError(
            f"scheduler {scheduler!r} did not answer within {timeout:g} s; check that a "
            "dask scheduler runs there and that no firewall is in the way."
        ) from None
    except OSError as exc:
        cause = exc.strerror or str(exc) or type(exc).__name__
        raise ValueError(
            f"scheduler {scheduler!r} cannot be reached ({cause}); start one with "
            "'dask scheduler' or give the address it prints."
        ) from None


def _listens_in_this_process(address: str) -> bool:
    """Whether an in-process scheduler of this process listens at ``address``
    (``IP/PID/N``, the part after ``inproc://``)."""
    try:
        from distributed.comm.inproc import global_manager

        # Raises ValueError for an address that is not IP/PID/N of this process.
        return global_manager.get_listener_for(address) is not None
    except Exception:  # not dask.distributed's layout (or an address not of here)
        return False
