"""Yaskawa HSES client: request/reply over UDP (:class:`HsesClient`).

UDP loses packets, so a request is resent with the same request ID after a timeout, and
stray replies (another request ID, malformed) are ignored. Packets and errors are in
:mod:`drivers.motoman.protocol`.
"""

from __future__ import annotations

import logging
import socket
import threading
import time

from drivers.motoman.protocol import (
    HSES_PORT,
    STATUS_OK,
    HsesProtocolError,
    HsesReply,
    HsesTimeoutError,
    hses_error,
    pack_request,
    unpack_reply,
)
from linecal_env.backend import ConnectionLostError

log = logging.getLogger(__name__)


# -- the protocol client ----------------------------------------------------------------
class HsesClient:
    """Request/reply over UDP with request IDs, timeouts and retries (thread-safe)."""

    def __init__(self, host: str, port: int = HSES_PORT, *, timeout_s: float = 0.5, retries: int = 3):
        if timeout_s <= 0 or retries < 0:
            raise ValueError("HSES timeout must be positive and retries >= 0")
        self.host = host
        self.port = port
        self.timeout_s = timeout_s
        self.retries = retries
        self.retransmissions = 0
        self._sock: socket.socket | None = None
        self._request_id = 0
        self._lock = threading.Lock()

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    def open(self) -> None:
        with self._lock:
            if self._sock is None:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    sock.connect((self.host, self.port))
                except OSError as exc:
                    sock.close()
                    raise ConnectionLostError(f"HSES {self.address}: {exc}") from None
                self._sock = sock

    def close(self) -> None:
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None

    def request(self, command: int, instance: int, attribute: int, service: int, payload: bytes = b"",
                *, retry: bool = True) -> bytes:
        """Send one request; return the reply payload or raise its named error.

        With ``retry`` the same packet (same request ID) is resent after each timeout, up
        to ``retries`` times; stray replies (another request ID, malformed) are ignored.
        """
        with self._lock:
            if self._sock is None:
                raise ConnectionLostError(f"HSES {self.address}: not open")
            self._request_id = (self._request_id + 1) & 0xFF
            rid = self._request_id
            packet = pack_request(rid, command, instance, attribute, service, payload)
            attempts = 1 + (self.retries if retry else 0)
            for attempt in range(attempts):
                if attempt:
                    self.retransmissions += 1
                    log.info("HSES %s: no reply to 0x%02X, resending (%d/%d)", self.address, command, attempt,
                             self.retries)
                try:
                    self._sock.send(packet)
                except OSError as exc:
                    raise ConnectionLostError(f"HSES {self.address}: send failed ({exc})") from None
                reply = self._await(rid, service, time.monotonic() + self.timeout_s)
                if reply is not None:
                    break
            else:
                raise HsesTimeoutError(
                    f"HSES {self.address}: no reply to command 0x{command:02X} after {attempts} attempt(s) "
                    f"of {self.timeout_s:g} s; check the cable, the IP address and that HSES is enabled"
                )
        if reply.status != STATUS_OK:
            raise hses_error(command, reply.status, reply.added_status)
        return reply.payload

    def _await(self, rid: int, service: int, deadline: float) -> HsesReply | None:
        assert self._sock is not None
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(2048)
            except TimeoutError:
                return None
            except ConnectionRefusedError:
                # ICMP port unreachable from a previous send: nobody listens (yet); keep waiting
                continue
            except OSError as exc:
                raise ConnectionLostError(f"HSES {self.address}: receive failed ({exc})") from None
            try:
                reply = unpack_reply(data)
            except HsesProtocolError as exc:
                log.warning("HSES %s: ignoring a malformed reply: %s", self.address, exc)
                continue
            if reply.request_id != rid:
                log.info("HSES %s: ignoring a stale reply (request ID %d, waiting for %d)", self.address,
                         reply.request_id, rid)
                continue
            if reply.service != (service + 0x80) & 0xFF:
                log.warning("HSES %s: ignoring a reply for service 0x%02X", self.address, reply.service)
                continue
            return reply
