"""Live MAVLink connections: URLs, reconnecting, stream requests.

URL forms (pymavlink's, plus a serial device with its baud rate):

=================================  ==========================================
``/dev/serial0:921600``            serial device at 921600 baud (``/dev/ttyACM0``
                                   alone uses ``[link] baud``; ``COM3:57600`` too)
``udpin:0.0.0.0:14550``            listen; replies go to whoever sent to us
``udpout:192.168.1.10:14550``      send to a ground station / router
``tcp:127.0.0.1:5760``             connect to a TCP server (SITL, MAVProxy)
``tcpin:0.0.0.0:5760``             accept one TCP client
=================================  ==========================================

pymavlink itself would take ``/dev/serial0:921600`` for a UDP address (any
``host:port``), hence :func:`parse_url`. Everything is opened with the
ardupilotmega dialect set explicitly and MAVLink 2 (pymavlink's default dialect
is ``all``, and its default wire protocol MAVLink 1).

A :class:`Link` never raises on I/O and never blocks: a serial device that
vanishes (USB pulled, flight controller rebooting) or a refused TCP connection
marks the link down; :meth:`Link.poll` reopens it every ``reconnect_delay_s``
until it is back. Host names are resolved, and TCP connections made, in a
background thread (a DNS timeout must not stall the estimator); a name that
does not resolve is an error in the log, retried every 10 s. Writes that fail
are dropped, counted and warned about.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import Optional

log = logging.getLogger("mavekf.link")

_DIALECT_SET = None


def setup_dialect(dialect: str = "ardupilotmega"):
    """Select MAVLink 2 and ``dialect`` in pymavlink's mavutil; returns the dialect module."""
    global _DIALECT_SET
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    if _DIALECT_SET != dialect or mavutil.current_dialect != dialect:
        mavutil.set_dialect(dialect)
        _DIALECT_SET = dialect
    return mavutil.mavlink


URL_OPTIONS = ("profile",)
"""What may follow a URL after ``?`` (``udpout:10.0.0.2:14550?profile=light``)."""


def split_url_options(url: str) -> tuple:
    """``(url, {option: value})``: a URL without its ``?key=value&...`` options."""
    url = url.strip()
    base, sep, query = url.partition("?")
    opts = {}
    if sep:
        for item in query.split("&"):
            key, eq, value = item.partition("=")
            if not eq or key not in URL_OPTIONS or not value:
                raise ValueError(f"{url}: unknown option {item!r} (known: {', '.join(o + '=...' for o in URL_OPTIONS)})")
            opts[key] = value
    return base, opts


def parse_url(url: str, default_baud: int = 921600) -> tuple:
    """``(kind, address, baud)``; kind is serial, udpin, udpout, tcp or tcpin."""
    url = url.strip()
    for prefix in ("udpin:", "udpout:", "udpbcast:", "tcp:", "tcpin:"):
        if url.startswith(prefix):
            addr = url[len(prefix):]
            if addr.count(":") != 1:
                raise ValueError(f"{url}: expected {prefix}HOST:PORT")
            host, port = addr.split(":")
            if not port.isdigit():
                raise ValueError(f"{url}: port must be a number")
            return prefix[:-1], addr, None
    if url.startswith("udp:"):
        raise ValueError(f"{url}: say udpin: (listen) or udpout: (send)")
    device, baud = url, default_baud
    for sep in (":", ","):
        head, _, tail = url.rpartition(sep)
        if head and tail.isdigit():
            device, baud = head, int(tail)
            break
    if not (device.startswith("/") or device.upper().startswith("COM")):
        raise ValueError(f"{url}: not a serial device (/dev/...) nor udpin:/udpout:/tcp:/tcpin:HOST:PORT")
    return "serial", device, baud


class Link:
    """One MAVLink connection that survives its device going away.

    ``recv()`` drains what is waiting and returns the messages (never blocks);
    ``write(data)`` sends packed bytes; ``fileno()`` is for ``select`` (``None``
    while down).
    """

    def __init__(self, url: str, *, baud: int = 921600, dialect: str = "ardupilotmega", reconnect_delay_s: float = 1.0, name: str = ""):
        self.url = url
        self.kind, self.address, self.baud = parse_url(url, baud)
        self.dialect = dialect
        self.name = name or url
        self.reconnect_delay_s = reconnect_delay_s
        self.conn = None
        self.up = False
        self.reconnects = 0
        self.errors = 0
        self.bytes_in = 0
        self.last_rx = None
        """``time.monotonic()`` of the last data received (None: nothing yet)."""
        self.bad_frames = 0
        """Garbage, CRC failures and unknown message ids seen (dropped here)."""
        self.write_failures = 0
        """Writes that failed (dropped), since the start."""
        self.wanted: Optional[frozenset] = None
        """Message ids to decode on a UDP link (``None``: all; see :func:`parse_datagram`);
        the daemon sets what its decoder and request handlers read (:meth:`want`)."""
        self.skipped_frames = 0
        """UDP datagrams of one whole frame of a type not in :attr:`wanted`: framed, not decoded."""
        self._fail_window = [0, None, 0.0]  # failures since the last warning, last error, time of the last warning
        self._next_try = 0.0
        self._down_logged = False
        self._opener = None
        self._opened = None
        self._closed = False
        self._resolve_failures = 0
        setup_dialect(self.dialect)
        self.open(first=True)

    def _in_background(self) -> bool:
        # a name to resolve (a DNS timeout takes seconds) or a TCP connect (a host
        # that drops SYNs takes minutes): never in the loop that runs the estimator
        if self.kind == "tcp":
            return True
        return self.kind in ("udpout", "udpbcast") and not _is_ip(self.address.rpartition(":")[0])

    def _make(self, address: str):
        from pymavlink import mavutil

        if self.kind == "serial":
            conn = mavutil.mavserial(address, baud=self.baud, source_system=255, source_component=0)
        else:
            conn = mavutil.mavlink_connection(f"{self.kind}:{address}", source_system=255, source_component=0, dialect=self.dialect,
                                              retries=0)  # one attempt: Link.poll retries without blocking the loop
            if self.kind == "tcp":
                conn.autoreconnect = False
        return conn

    def open(self, first: bool = False) -> bool:
        """(Re)open the connection. A serial device or TCP server that is not
        there yet is waited for; a UDP port we cannot bind is a configuration
        error, raised as ``OSError`` on the first attempt. A host name is
        resolved, and a TCP connection made, in a background thread: the link
        is down until :meth:`poll` finds it done."""
        if self._in_background():
            self._open_in_background()
            return False
        try:
            conn = self._make(self.address)
        except Exception as exc:  # SerialException, OSError, ...
            if first and self.kind in ("udpin", "udpout", "udpbcast", "tcpin"):
                raise OSError(f"{self.url}: {exc}") from None
            self._open_failed(exc)
            return False
        self._install(conn)
        return True

    def _open_in_background(self) -> None:
        import threading

        if self._opener is not None:
            return
        host, _, port = self.address.rpartition(":")

        def work():
            import socket

            try:
                try:
                    ip = host if _is_ip(host) else socket.getaddrinfo(host, int(port), socket.AF_INET)[0][4][0]
                except OSError as exc:
                    self._opened = (None, _ResolveError(f"cannot resolve {host!r} ({exc.strerror or exc})"))
                    return
                conn = self._make(f"{ip}:{port}")
                if self._closed:
                    conn.close()
                    return
                self._opened = (conn, None)
            except Exception as exc:  # handed to the loop, which logs it
                self._opened = (None, exc)

        self._opened = None
        self._opener = threading.Thread(target=work, name=f"open {self.url}", daemon=True)
        self._opener.start()

    def _open_failed(self, exc) -> None:
        self.conn = None
        self.up = False
        resolving = isinstance(exc, _ResolveError)
        delay = max(self.reconnect_delay_s, 10.0) if resolving else self.reconnect_delay_s
        self._next_try = time.monotonic() + delay
        if resolving:
            self._resolve_failures += 1
            n = self._resolve_failures
            if n == 1 or n % max(1, int(300 / delay)) == 0:  # then every ~5 min
                log.error("%s: %s; retrying every %.0f s (%d attempts so far); the estimator and the other links run on",
                          self.name, exc, delay, n)
            self._down_logged = True
        elif not self._down_logged:
            log.warning("%s: cannot open (%s); retrying every %.1f s", self.name, exc, self.reconnect_delay_s)
            self._down_logged = True

    def _install(self, conn) -> None:
        conn.mav.robust_parsing = True
        if self.kind == "serial":
            # never block the loop on a full output buffer (a pty nobody reads, a
            # UART with flow control): a dropped estimate is better than a stall
            conn.port.write_timeout = 0
        self.conn = conn
        if not self.up and self._down_logged:
            self.reconnects += 1
            log.warning("%s: link is %s", self.name, "up" if self._resolve_failures else "back")
        self._resolve_failures = 0
        self.up = True
        self._down_logged = False

    def fileno(self) -> Optional[int]:
        c = self.conn
        if c is None:
            return None
        try:
            return c.port.fileno() if self.kind != "serial" else c.fd
        except Exception:
            return None

    def _lost(self, exc) -> None:
        self.errors += 1
        if self.up:
            log.warning("%s: link lost (%s); reconnecting", self.name, exc)
            self._down_logged = True
        self.up = False
        try:
            if self.conn is not None:
                self.conn.close()
        except Exception:
            pass
        self.conn = None
        self._next_try = time.monotonic() + self.reconnect_delay_s

    def poll(self) -> None:
        """Reopen a link that is down, at most every ``reconnect_delay_s``; take
        over a connection opened in the background."""
        if self._opener is not None:
            done = self._opened
            if done is None:
                return  # still resolving / connecting
            self._opener = None
            conn, exc = done
            if conn is not None:
                self._install(conn)
            else:
                self._open_failed(exc)
            return
        if self.conn is None and time.monotonic() >= self._next_try:
            self.open()

    def want(self, names) -> None:
        """Decode only messages of these type names on a UDP link (``None``: all)."""
        if names is None:
            self.wanted = None
            return
        names = {str(n).upper() for n in names}
        self.wanted = frozenset(i for i, cls in setup_dialect(self.dialect).mavlink_map.items() if cls.msgname in names)

    def recv(self, limit: int = 1000) -> list:
        """Every complete message waiting on the link (never blocks)."""
        c = self.conn
        if c is None:
            return []
        if self.kind in ("udpin", "udpout"):
            return self._recv_udp(c, limit)
        out = []
        udp = self.kind.startswith("udp")
        try:
            for _ in range(limit):
                data = self._tcp_recv(c) if self.kind == "tcp" else c.recv(65535 if udp else 4096)
                if not data:
                    if self.kind == "serial" and getattr(c, "portdead", False):
                        raise OSError("serial port dead")
                    break
                self.bytes_in += len(data)
                self.last_rx = time.monotonic()
                for m in (parse_datagram_robust(c.mav, data) if udp else parse_all(c.mav, data)):
                    if m._type == "BAD_DATA":
                        # line noise, a corrupt or truncated frame, an unknown message id
                        self.bad_frames += 1
                    else:
                        out.append(m)
        except Exception as exc:
            self._lost(exc)
        return out

    def _recv_udp(self, c, limit: int) -> list:
        # the socket itself, not pymavlink's mavudp.recv (a call, a try and the
        # client bookkeeping per datagram): a udpin link replies to every
        # address that has sent to it (mavudp.write), hence ``clients``
        sock = c.port
        server = c.udp_server
        clients = c.clients
        mav = c.mav
        wanted = self.wanted
        out = []
        got = 0
        try:
            for _ in range(limit):
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                    break  # (refused: an ICMP for something we sent; pymavlink ignores it too)
                got += len(data)
                if server:
                    if addr not in clients:
                        clients.add(addr)
                    if c.timeout > 0:
                        c.clients_last_alive[addr] = time.time()
                msgs = parse_datagram(mav, data, wanted)
                if msgs is None:
                    self.skipped_frames += 1
                    continue
                for m in msgs:
                    t = m._type
                    if t == "BAD_DATA" or (wanted is not None and t.startswith("UNKNOWN_")):
                        # (an unknown id is never wanted, and its CRC cannot be checked: where
                        # only some types are read, it is a false start inside a damaged frame)
                        self.bad_frames += 1
                    else:
                        out.append(m)
        except Exception as exc:
            self._lost(exc)
        if got:
            self.bytes_in += got
            self.last_rx = time.monotonic()
        return out

    @staticmethod
    def _tcp_recv(c) -> bytes:
        # pymavlink's mavtcp would print "EOF on TCP socket" and return b"" forever
        # (a busy loop) or block in its own reconnect loop; a closed peer is a lost link
        try:
            data = c.port.recv(4096)
        except (BlockingIOError, InterruptedError):
            return b""
        if not data:
            raise OSError("connection closed by the peer")
        return data

    def write(self, data: bytes) -> bool:
        """Send ``data``; False if it could not be sent (dropped, counted, warned
        about at most every 30 s). Never blocks."""
        c = self.conn
        if c is None:
            return False
        try:
            if self.kind == "serial":
                c.port.write(data)
            elif self.kind == "udpout":
                c.port.sendto(data, c.destination_addr)  # pymavlink's write would hide the error
            else:
                r = c.write(data)
                if r == -1:
                    raise OSError("write failed")
        except Exception as exc:
            self._write_failed(exc)
            if self.kind in ("serial", "tcp", "tcpin"):
                self._lost(exc)
            return False
        w = self._fail_window
        if w[0] and time.monotonic() - w[2] > 30.0:
            log.warning("%s: %d writes failed since the last warning (last: %s); writing again", self.name, w[0], w[1])
            w[0], w[2] = 0, time.monotonic()
        return True

    def _write_failed(self, exc) -> None:
        self.write_failures += 1
        w = self._fail_window
        w[0] += 1
        w[1] = exc
        now = time.monotonic()
        if now - w[2] > 30.0:
            log.warning("%s: %d writes failed (last: %s); what cannot be sent is dropped, the estimator runs on", self.name, w[0], exc)
            w[0], w[2] = 0, now

    def close(self) -> None:
        self._closed = True
        try:
            if self.conn is not None:
                self.conn.close()
        except Exception:
            pass
        self.conn = None
        self.up = False


class _ResolveError(OSError):
    """A host name that did not resolve."""


def _is_ip(host: str) -> bool:
    import ipaddress

    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False


# ------------------------------------------------------------------ parsing

def drop_partial(mav) -> None:
    """Forget an incomplete frame in pymavlink's parser buffer."""
    if len(mav.buf) - mav.buf_index:
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = 8


def parse_all(mav, data: bytes) -> list:
    """All messages in ``data`` (appended to ``mav``'s buffer), resynchronising
    after a bad frame.

    pymavlink's parser, on a frame whose CRC fails, throws away the whole frame
    length its (garbage) header claimed: a stray 0xFD in line noise can swallow
    the good packets after it. Here the parser restarts one byte after the false
    start instead, so garbage costs only itself (the C library does the same).
    BAD_DATA results are returned too (the decoder ignores them; they are counted).

    Two more false starts are restarted the same way, since nothing vouches for
    the length they claimed: a frame with a message id the dialect does not
    know (pymavlink cannot check its CRC without the id's CRC_EXTRA, so line
    noise with a random id "decodes") and a frame whose CRC passed by chance
    (1 in 65 536 per stray magic byte) but whose payload is longer than its
    message type can be. The first is still returned (as pymavlink's
    ``UNKNOWN_<id>``), the second as BAD_DATA.
    """
    mav.buf.extend(data)
    parse = mav._MAVLink__parse_char_legacy
    bad_data = sys.modules[type(mav).__module__].MAVLink_bad_data
    out = []
    while True:
        start = mav.buf_index
        try:
            m = parse()
        except Exception:  # robust_parsing is on; belt and braces
            m = None
            mav.buf_index = start + 1
        if m is None:
            break
        t = m._type
        if t == "BAD_DATA":
            if m.reason != "Bad prefix":
                mav.buf_index = start + 1
                mav.expected_length = 8
        elif t.startswith("UNKNOWN_"):
            mav.buf_index = start + 1
            mav.expected_length = 8
        else:
            buf = m._msgbuf
            if buf[1] > m.unpacker.size:  # payload longer than the type allows: a chance CRC match
                mav.buf_index = start + 1
                mav.expected_length = 8
                m = bad_data(buf, "payload longer than the message type allows")
        out.append(m)
    if mav.buf_index and mav.buf_index >= len(mav.buf):
        mav.buf = bytearray()
        mav.buf_index = 0
    elif mav.buf_index > 65536:
        del mav.buf[:mav.buf_index]
        mav.buf_index = 0
    return out


def parse_datagram(mav, data: bytes, wanted: Optional[frozenset] = None) -> Optional[list]:
    """All messages in one UDP datagram.

    A datagram that is exactly one MAVLink 2 frame (what autopilots, routers
    and the simulator send: its length byte, flags and size agree, as
    pymavlink's parser reads them) goes straight to pymavlink's ``decode``
    (CRC, signature, payload, message object): pymavlink's stream parser
    would only find the same frame boundaries, at ~2 µs more a message. With
    ``wanted`` (message ids), such a frame of a known type not wanted is not
    decoded at all: ``None`` is returned (the caller counts it; its CRC is not
    checked, as nobody reads it). Anything else (several frames, MAVLink 1,
    garbage, a CRC failure, an unknown id, a payload longer than its type)
    goes through :func:`parse_datagram_robust` as a whole."""
    n = len(data)
    if n >= 12 and data[0] == 0xFD and not mav.buf_index and not mav.buf:
        flags = data[2]
        if flags <= 1 and n == data[1] + (25 if flags else 12):
            msg_id = data[7] | data[8] << 8 | data[9] << 16
            size = _max_payload(mav).get(msg_id)
            if size is not None and data[1] <= size:
                if wanted is not None and msg_id not in wanted:
                    return None
                try:
                    m = mav.decode(bytearray(data))
                except Exception:
                    m = None  # a CRC failure, a bad signature: counted by the robust path
                if m is not None:
                    return [m]
    return parse_datagram_robust(mav, data)


_MAX_PAYLOAD: dict = {}


def _max_payload(mav) -> dict:
    """``{message id: longest payload}`` of ``mav``'s dialect (its known ids)."""
    module = sys.modules[type(mav).__module__]
    sizes = _MAX_PAYLOAD.get(module)
    if sizes is None:
        sizes = _MAX_PAYLOAD[module] = {i: cls.unpacker.size for i, cls in module.mavlink_map.items()}
    return sizes


def parse_datagram_robust(mav, data: bytes) -> list:
    """All messages in one UDP datagram, by pymavlink's stream parser. MAVLink
    packets never span datagrams,
    so a frame still incomplete at the datagram's end is a false start (a
    stray magic byte, a corrupted length), not the beginning of the next
    datagram: the parser restarts one byte after it until the datagram is
    used up, so the good packets the false length covered are not lost
    (dropping the partial frame would drop them with it)."""
    drop_partial(mav)
    out = parse_all(mav, data)
    while len(mav.buf) - mav.buf_index > 0:
        mav.buf_index += 1
        mav.expected_length = 8
        out.extend(parse_all(mav, b""))
    return out


# ------------------------------------------------------------------ streams

# What we ask an ArduPilot / PX4 autopilot for, by message id.
MSG_IDS = {
    "RAW_IMU": 27, "SCALED_IMU": 26, "SCALED_IMU2": 116, "HIGHRES_IMU": 105,
    "SCALED_PRESSURE": 29, "GPS_RAW_INT": 24, "ATTITUDE": 30, "AHRS2": 178,
    "WIND": 168, "GLOBAL_POSITION_INT": 33,
}
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_AUTOPILOT_PX4 = 12
# REQUEST_DATA_STREAM ids (ArduPilot before SET_MESSAGE_INTERVAL): RAW_SENSORS
# carries RAW_IMU + SCALED_PRESSURE, EXTENDED_STATUS GPS_RAW_INT, EXTRA1 ATTITUDE,
# EXTRA3 AHRS2 + WIND, POSITION GLOBAL_POSITION_INT.
DATA_STREAMS = {"imu": 1, "gps": 2, "attitude": 10, "extra3": 12, "position": 6}


def stream_plan(link_cfg, autopilot_type: Optional[int]) -> list:
    """``[(message name, rate Hz)]`` to request from this autopilot."""
    imu = "HIGHRES_IMU" if autopilot_type == MAV_AUTOPILOT_PX4 else "RAW_IMU"
    plan = [(imu, link_cfg.imu_rate_hz), ("SCALED_PRESSURE", link_cfg.pressure_rate_hz), ("GPS_RAW_INT", link_cfg.gps_rate_hz),
            ("ATTITUDE", link_cfg.attitude_rate_hz), ("GLOBAL_POSITION_INT", link_cfg.gps_rate_hz)]
    if autopilot_type != MAV_AUTOPILOT_PX4:
        plan += [("AHRS2", link_cfg.attitude_rate_hz), ("WIND", 1.0)]
    return [(n, r) for n, r in plan if r > 0]


def stream_requests(target_system: int, target_component: int, plan: list, legacy: bool = False) -> list:
    """COMMAND_LONG SET_MESSAGE_INTERVAL per stream (or, with ``legacy``,
    REQUEST_DATA_STREAM per ArduPilot stream group), as pymavlink messages to
    pack on the master link's stream (our ids, its sequence, signing)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    out = []
    if not legacy:
        for name, hz in plan:
            out.append(mavlink.MAVLink_command_long_message(target_system, target_component, MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                            MSG_IDS[name], 1e6 / hz, 0, 0, 0, 0, 0))
        return out
    rates = dict(plan)
    groups = {
        DATA_STREAMS["imu"]: max(rates.get("RAW_IMU", 0), rates.get("SCALED_PRESSURE", 0)),
        DATA_STREAMS["gps"]: rates.get("GPS_RAW_INT", 0),
        DATA_STREAMS["attitude"]: rates.get("ATTITUDE", 0),
        DATA_STREAMS["extra3"]: rates.get("AHRS2", 0),
        DATA_STREAMS["position"]: rates.get("GLOBAL_POSITION_INT", 0),
    }
    for stream, hz in groups.items():
        if hz > 0:
            out.append(mavlink.MAVLink_request_data_stream_message(target_system, target_component, stream, max(1, int(round(hz))), 1))
    return out
