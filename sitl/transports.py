"""Where the packets go: UDP out/in, TCP server, serial, tlog; link faults.

Every transport is non-blocking: a missing UDP peer, a full TCP socket or a
serial port nobody reads never stalls the simulation (the bytes are dropped
and counted, as a radio link would lose them).
"""

from __future__ import annotations

import random
import socket
import struct
import time


class Transport:
    name = "?"
    dropped = 0
    sent = 0

    def write(self, buf: bytes) -> None:
        raise NotImplementedError

    def poll(self) -> list:
        """Bytes received since the last poll (list of bytes objects)."""
        return []

    def close(self) -> None:
        pass


def _split_host_port(rest: str, spec: str):
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"{spec!r}: expected HOST:PORT")
    return host or "127.0.0.1", int(port)


class UdpOut(Transport):
    def __init__(self, host: str, port: int):
        self.name = f"udpout:{host}:{port}"
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)

    def write(self, buf):
        try:
            self.sock.sendto(buf, self.addr)
            self.sent += 1
        except OSError:  # ECONNREFUSED from an earlier ICMP, ENOBUFS, EAGAIN: peer missing or slow
            self.dropped += 1

    def poll(self):
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNREFUSED reported on recv: nobody listening yet
                break
            out.append(data)
        return out

    def close(self):
        self.sock.close()


class UdpIn(Transport):
    """Listen; send to whoever sent us the last datagram (nothing before that)."""

    def __init__(self, host: str, port: int):
        self.name = f"udpin:{host}:{port}"
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.peer = None

    def write(self, buf):
        if self.peer is None:
            self.dropped += 1
            return
        try:
            self.sock.sendto(buf, self.peer)
            self.sent += 1
        except OSError:
            self.dropped += 1

    def poll(self):
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self.peer = addr
            out.append(data)
        return out

    def close(self):
        self.sock.close()


class TcpIn(Transport):
    """TCP server: every connected client gets the stream and may send commands."""

    MAX_BACKLOG = 1 << 20

    def __init__(self, host: str, port: int):
        self.name = f"tcpin:{host}:{port}"
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind((host, port))
        self.srv.listen(4)
        self.srv.setblocking(False)
        self.clients = []  # [sock, pending bytearray]

    def _accept(self):
        while True:
            try:
                c, _ = self.srv.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            c.setblocking(False)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append([c, bytearray()])

    def _drop(self, cl):
        try:
            cl[0].close()
        except OSError:
            pass
        self.clients.remove(cl)

    def write(self, buf):
        self._accept()
        if not self.clients:
            self.dropped += 1
            return
        for cl in list(self.clients):
            pend = cl[1]
            pend += buf
            try:
                n = cl[0].send(pend)
                del pend[:n]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._drop(cl)
                continue
            if len(pend) > self.MAX_BACKLOG:  # a client that stopped reading
                self._drop(cl)
        self.sent += 1

    def poll(self):
        self._accept()
        out = []
        for cl in list(self.clients):
            while True:
                try:
                    data = cl[0].recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    self._drop(cl)
                    break
                if not data:
                    self._drop(cl)
                    break
                out.append(data)
        return out

    def close(self):
        for cl in list(self.clients):
            self._drop(cl)
        self.srv.close()


class SerialOut(Transport):
    def __init__(self, path: str, baud: int):
        import serial  # pyserial

        self.name = f"serial:{path}:{baud}"
        self.port = serial.Serial(path, baudrate=baud, timeout=0, write_timeout=0)
        self._timeout_exc = serial.SerialTimeoutException
        self._serial_exc = serial.SerialException

    def write(self, buf):
        try:
            self.port.write(buf)
            self.sent += 1
        except self._timeout_exc:
            self.dropped += 1
        except (self._serial_exc, OSError):
            self.dropped += 1

    def poll(self):
        try:
            n = self.port.in_waiting
            return [self.port.read(n)] if n else []
        except (self._serial_exc, OSError):
            return []

    def close(self):
        try:
            self.port.close()
        except Exception:
            pass


def open_transport(spec: str) -> Transport:
    """udpout:HOST:PORT, udpin:HOST:PORT (udp: = udpin, as mavutil), tcpin:HOST:PORT,
    serial:PATH[:BAUD], /dev/PATH[:BAUD] (default 115200 baud)."""
    low = spec.lower()
    for pre, cls in (("udpout:", UdpOut), ("udpin:", UdpIn), ("udp:", UdpIn), ("tcpin:", TcpIn)):
        if low.startswith(pre):
            return cls(*_split_host_port(spec[len(pre):], spec))
    if low.startswith("tcp:"):
        raise ValueError(f"{spec!r}: the simulator is a server, use tcpin:HOST:PORT")
    path = spec[len("serial:"):] if low.startswith("serial:") else spec
    if path.startswith("/") or path.upper().startswith("COM"):
        baud = 115200
        head, sep, tail = path.rpartition(":")
        if sep and tail.isdigit():
            path, baud = head, int(tail)
        return SerialOut(path, baud)
    raise ValueError(f"unknown output {spec!r} (udpout:H:P, udpin:H:P, tcpin:H:P, serial:PATH:BAUD)")


class TlogWriter:
    """Standard tlog framing: 8-byte big-endian UNIX-epoch µs before each packet."""

    def __init__(self, path: str, epoch_us: int):
        self.f = open(path, "wb", buffering=1 << 20)
        self.epoch_us = epoch_us
        self.bytes = 0
        self._pk = struct.Struct(">Q").pack

    def write(self, buf: bytes, t_us: int):
        self.f.write(self._pk(self.epoch_us + t_us))
        self.f.write(buf)
        self.bytes += 8 + len(buf)

    def close(self):
        self.f.close()


class Link:
    """Fan-out to every output, pacing real time, applying link faults."""

    def __init__(self, transports, tlog: TlogWriter | None, faults, seed: int, speedup: float):
        self.transports = list(transports)
        self.tlog = tlog
        self.faults = faults
        self.rng = random.Random(f"mavekf-sitl:{seed}:link")
        self.speedup = speedup
        self.wall0 = None
        self.packets = 0
        self.bytes = 0
        self.corrupted = 0
        self.duplicated = 0
        self.swapped = 0
        self._next_corrupt = self._geom(0.01)
        self._burst = 0
        self._held = None
        self._corrupt = faults.of("corrupt_bytes") if faults else []
        self._dupre = faults.of("duplicate_reorder") if faults else []

    def _geom(self, p: float) -> int:
        if p <= 0:
            return 1 << 62
        if p >= 1:
            return 0
        u = self.rng.random()
        return int(__import__("math").log(1.0 - u) / __import__("math").log(1.0 - p))

    def start_clock(self):
        self.wall0 = time.monotonic()

    def __call__(self, buf: bytes, t_us: int):
        t = t_us * 1e-6
        if self._corrupt:
            for f in self._corrupt:
                if f.active(t):
                    buf = self._corrupt_bytes(buf, f.value)
                    break
        if self._dupre:
            active = next((f for f in self._dupre if f.active(t)), None)
            if active is not None or self._held is not None:
                self._shape(buf, t_us, active)
                return
        self._out(buf, t_us)

    def _corrupt_bytes(self, buf: bytes, p: float) -> bytes:
        n = len(buf)
        if self._next_corrupt >= n:
            self._next_corrupt -= n
            return buf
        b = bytearray(buf)
        i = self._next_corrupt
        while i < n:
            b[i] ^= self.rng.randrange(1, 256)
            self.corrupted += 1
            i += 1 + self._geom(p)
        self._next_corrupt = i - n
        return bytes(b)

    def _shape(self, buf, t_us, fault):
        if self._held is not None:  # complete a swap: the later packet goes first
            held = self._held
            self._held = None
            self._out(buf, t_us)
            self._out(held, t_us)
            self.swapped += 1
            return
        if self._burst == 0 and fault is not None and self.rng.random() < fault.value:
            self._burst = 6
        if self._burst > 0:
            self._burst -= 1
            if self.rng.random() < 0.5:
                self._out(buf, t_us)
                self._out(buf, t_us)
                self.duplicated += 1
            else:
                self._held = buf
            return
        self._out(buf, t_us)

    def _out(self, buf, t_us):
        if self.speedup > 0 and self.wall0 is not None:
            target = self.wall0 + t_us * 1e-6 / self.speedup
            d = target - time.monotonic()
            if d > 0.0005:
                time.sleep(d)
        self.packets += 1
        self.bytes += len(buf)
        if self.tlog is not None:
            self.tlog.write(buf, t_us)
        for tr in self.transports:
            tr.write(buf)

    def flush(self, t_us):
        if self._held is not None:
            held, self._held = self._held, None
            self._out(held, t_us)

    def poll(self):
        data = []
        for tr in self.transports:
            data.extend(tr.poll())
        return data

    def close(self):
        for tr in self.transports:
            tr.close()
        if self.tlog is not None:
            self.tlog.close()
