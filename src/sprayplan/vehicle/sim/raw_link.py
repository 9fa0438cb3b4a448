"""An in-process link between the simulator and MAVSDK's ``raw://`` connection.

MAVSDK hands the bytes it would send to a callback and takes received bytes by a call, so a
test (or a dry run) can connect MAVSDK and the simulator in one process with no sockets.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

from pymavlink.dialects.v20 import common as mav


class RawLink:
    """The simulator's side: ``.mav`` sends into MAVSDK, ``recv_msg()`` reads what it sent.

    ``sdk`` is a synchronous ``mavsdk.mavsdk.Mavsdk`` with a ``raw://`` connection (the
    asyncio ``Mavsdk`` keeps one as ``_mavsdk``).
    """

    def __init__(self, sdk: Any) -> None:
        self._sdk = sdk
        self._chunks: deque[bytes] = deque()
        self._pending: deque[Any] = deque()
        self._lock = threading.Lock()
        self.mav = mav.MAVLink(self, srcSystem=1, srcComponent=1)
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._handle = sdk.subscribe_raw_bytes_to_be_sent(self._from_sdk)

    def write(self, data: bytes) -> None:
        """pymavlink writes each packed message here: hand it to MAVSDK."""
        self._sdk.pass_received_raw_bytes(bytes(data))

    def _from_sdk(self, data: bytes) -> None:
        with self._lock:
            self._chunks.append(bytes(data))

    def recv_msg(self) -> Any:
        if not self._pending:
            with self._lock:
                chunks = list(self._chunks)
                self._chunks.clear()
            for chunk in chunks:
                for msg in self._parser.parse_buffer(chunk) or []:
                    if msg.get_type() != "BAD_DATA":
                        self._pending.append(msg)
        return self._pending.popleft() if self._pending else None
