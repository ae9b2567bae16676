"""``mavekf run``: the live companion daemon.

::

    mavekf run --master /dev/serial0:921600 --out udpout:192.168.1.10:14550
    mavekf run --master udpin:0.0.0.0:14550 --config /etc/mavekf.toml
    mavekf run --print-config > mavekf.toml

One thread, one ``select`` loop: messages from the master link go through the
shared :class:`~mavekf.pipeline.Pipeline` (decoder → CascadedEKF → sinks); our
estimates go back out on the master link and every ``--out``; requests
addressed to us (COMMAND_LONG, FTP) are answered by
:class:`~mavekf.publish.mavlink_out.RequestHandler`, parameter requests by
:class:`~mavekf.publish.params.ParameterServer`. The loop wakes as soon as a
packet arrives (latency from a RAW_IMU to our ATTITUDE is a fraction of a
millisecond, see ``mavekf bench latency``) and otherwise every 50 ms for the
timers: HEARTBEAT at 1 Hz, the status line, stream requests and reconnects.
"""

from __future__ import annotations

import logging
import math
import select
import signal
import sys
import time
from typing import Optional

from mavekf.estimation import CLI_CHOICES

log = logging.getLogger("mavekf.daemon")


def add_arguments(parser) -> None:
    parser.add_argument("--master", metavar="URL", help="autopilot link: /dev/serial0:921600, udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT")
    parser.add_argument("--out", metavar="URL", action="append", default=[], help="also publish our estimates here (repeatable)")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (see --print-config)")
    parser.add_argument("--estimator", choices=CLI_CHOICES, default=None,
                        help="cascade, ins or vgo (default: [estimator] kind of the config, ins)")
    parser.add_argument("--print-config", action="store_true", help="print the configuration (defaults, or FILE's values) as TOML and exit")
    parser.add_argument("--log-level", choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="logging level (default: [logging] level)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (tests, benchmarks)")
    parser.add_argument("--status-interval", type=float, metavar="S", help="one status line every S seconds (0: none)")


def setup_logging(level: str, file: str = "") -> None:
    root = logging.getLogger()
    if not any(getattr(h, "_mavekf", False) for h in root.handlers):
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
        h._mavekf = True
        root.addHandler(h)
        if file:
            fh = logging.FileHandler(file)
            fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
            fh._mavekf = True
            root.addHandler(fh)
    root.setLevel(getattr(logging, level.upper(), logging.INFO))


class Daemon:
    """The live loop. ``extra_sinks`` are added to the pipeline (the demo's live view)."""

    def __init__(self, config, master_url: str, out_urls=(), extra_sinks=(), estimator=None):
        from mavekf.decode.mavlink_to_si import MavlinkDecoder
        from mavekf.link.connections import Link, setup_dialect, split_url_options
        from mavekf.publish.mavlink_out import MavlinkOutSink, Output, RequestHandler
        from mavekf.publish.params import ParameterServer
        from mavekf.publish.si_to_mavlink import MavlinkEncoder, load_signing_key
        from mavekf.wiring import build_pipeline

        self.cfg = config
        lc = config.link
        oc = config.output
        setup_dialect(lc.dialect)
        master_url, master_opts = split_url_options(master_url)
        if master_opts:
            raise ValueError(f"{master_url}: the master's profile is [output] master_profile, not a URL option")
        profiles = [oc.profile(oc.master_profile)]  # a bad name is an error here, before any link opens
        outs = []
        for u in out_urls:
            base, opts = split_url_options(u)
            name = opts.get("profile", oc.out_profile)
            profiles.append(oc.profile(name))
            outs.append((base, name))
        self.master = Link(master_url, baud=lc.baud, dialect=lc.dialect, reconnect_delay_s=lc.reconnect_delay_s, name=f"master {master_url}")
        self.outs = [Link(u, baud=lc.baud, dialect=lc.dialect, reconnect_delay_s=lc.reconnect_delay_s, name=f"out {u}") for u, _ in outs]
        self.links = [self.master] + self.outs
        key = load_signing_key(lc.signing_key_file) if lc.signing_key_file else None
        self.encoder = MavlinkEncoder(sysid=oc.sysid or 1, compid=oc.compid, signing_key=key)
        names = [oc.master_profile] + [n for _, n in outs]
        # one Output (own sequence numbers, own profile) per link, the master's first
        self.outputs = [Output(link, self.encoder.stream(), prof, oc, name=("master" if i == 0 else link.url), profile_name=pn, to_autopilot=i == 0)
                        for i, (link, prof, pn) in enumerate(zip(self.links, profiles, names))]
        self.master_out = self.outputs[0]
        self._output_of = {id(o.link): o for o in self.outputs}
        self.decoder = MavlinkDecoder(config.input, own_compid=oc.compid)
        self.out_sink = MavlinkOutSink(self.encoder, self.outputs, oc)
        self.requests = RequestHandler(self.out_sink)
        self.params = ParameterServer(self)
        # estimator: None = the configured kind, or an estimator object (the demo's, tests')
        self.pipeline = build_pipeline(self.decoder, config, estimator, [self.out_sink, *extra_sinks])
        self.estimator = self.pipeline.estimator
        self.stop_requested = False
        self.started = None
        self._vehicle_known = False
        self._next_hb = 0.0
        self._next_timers = 0.0
        self._boot_seen = 0
        self._req_time = None
        self._req_mode = None
        self._interval_acks = {"ok": 0, "bad": 0}
        self._param_next = 0.0
        self._param_tries = 0
        self._last_imu_wall = None
        self._master_silent = False
        self._imu_count_seen = 0
        self._status = StatusLine(self)
        self.status_interval_s = config.logging.status_interval_s
        self._conns = None  # the links' connections when the poll set was built
        self._poller = None
        self._fd_links: dict = {}
        self._decode_what_is_read()
        self.pipeline.sinks_changed.append(self._decode_what_is_read)

    def _decode_what_is_read(self) -> None:
        """UDP links decode only what something here reads (the rest is framed
        and counted, :func:`~mavekf.link.connections.parse_datagram`): the
        master the decoder's types and the requests, the other links the
        requests. A sink that sees every input (a tlog copy) wants all; the
        simulator's truth messages are decoded only for a sink that takes
        references (the cross-check ignores truth). Re-derived when a sink is
        added to the pipeline later."""
        from mavekf.decode.mavlink_to_si import TRUTH_TYPES

        pipeline = self.pipeline
        types = getattr(self.decoder, "message_types", None)
        if types is None or pipeline.reads_every_input:
            self.master.want(None)
        else:
            if not pipeline.reads_references:
                types = types - TRUTH_TYPES
            self.master.want(types | _REQUEST_TYPES)
        for link in self.outs:
            link.want(_REQUEST_TYPES)

    # ---------------------------------------------------------------- loop

    def run(self, duration: Optional[float] = None, until=None) -> int:
        """Loop until stopped (signal, ``request_stop``), ``duration`` seconds have
        passed, or ``until()`` returns true (checked every loop)."""
        import gc

        # Everything loaded so far (modules, numpy, the WMM coefficients) lives for
        # the whole run: keep it out of the collector's full passes, so that those
        # (which hold up the loop while they run) stay short.
        gc.collect()
        gc.freeze()
        self.started = time.monotonic()
        end = self.started + duration if duration else math.inf
        hb_timeout = self.cfg.link.heartbeat_timeout_s
        log.info("mavekf running: master %s, outs %s, publishing as compid %d", self.master.url, [o.url for o in self.outs] or "none", self.encoder.compid)
        next_status = self.started + self.status_interval_s if self.status_interval_s > 0 else math.inf
        try:
            while not self.stop_requested:
                now = time.monotonic()
                if now >= end or (until is not None and until()):
                    break
                self.step(min(0.05, max(0.0, end - now)))
                now = time.monotonic()
                if now >= next_status:
                    next_status = now + self.status_interval_s
                    log.info("%s", self._status.line())
                if hb_timeout > 0 and self.decoder.sysid is None and now - self.started > hb_timeout:
                    log.error("no autopilot HEARTBEAT on %s within %.0f s", self.master.url, hb_timeout)
                    return 1
        finally:
            self.final_status = self._status.line()
            self.close()
        return 0

    def _wait(self, timeout: float) -> list:
        """The links with data (or an error) after waiting up to ``timeout``.
        The descriptors are registered once (``poll``) and again only when a
        link's connection changed (lost, reopened), not on every wake-up."""
        conns = [link.conn for link in self.links]
        if conns != self._conns:
            self._conns = conns
            self._fd_links = {}
            for link in self.links:
                fd = link.fileno()
                if fd is not None:
                    self._fd_links[fd] = link
            if hasattr(select, "poll"):
                self._poller = select.poll()
                for fd in self._fd_links:
                    self._poller.register(fd, select.POLLIN)
        fd_links = self._fd_links
        if not fd_links:
            time.sleep(timeout)
            return []
        try:
            if self._poller is not None:
                return [fd_links[fd] for fd, _ in self._poller.poll(timeout * 1000.0)]
            ready, _, _ = select.select(list(fd_links), [], [], timeout)
            return [fd_links[fd] for fd in ready]
        except (OSError, ValueError, KeyError):
            self._conns = None  # a descriptor went bad under us: register again
            time.sleep(min(timeout, 0.01))
            return []

    def step(self, timeout: float) -> None:
        """Wait up to ``timeout`` for data, process all of it, run the timers."""
        ready = self._wait(timeout)
        master = self.master
        for link in ready:
            if link is master:
                process = self.pipeline.process
                for m in master.recv():
                    process(m)
                    if m._type in _REQUEST_TYPES:
                        if m._type == "COMMAND_ACK":
                            self._on_ack(m)
                        else:
                            self._request(m, self.master_out)
            else:
                out = self._output_of[id(link)]
                for m in link.recv():
                    if m._type in _REQUEST_TYPES:
                        self._request(m, out)
        now = time.monotonic()
        if now >= self._next_timers or not ready:
            self._next_timers = now + 0.02
            self._timers()

    def _request(self, m, out) -> None:
        """A request that may be addressed to us, answered on ``out`` (the Output it came in on)."""
        if m._type in _PARAM_REQUESTS:
            self.params.handle(m, out)
        else:
            self.requests.handle(m, out)

    def _timers(self) -> None:
        now = time.monotonic()
        for link in self.links:
            if not link.up:
                link.poll()
        self._check_master_silence(now)
        dec = self.decoder
        if not self._vehicle_known and dec.sysid is not None:
            self._vehicle_known = True
            if not self.cfg.output.sysid:
                self.encoder.sysid = dec.sysid
            self.out_sink.autopilot_target = (dec.sysid, dec.compid)
            log.info("autopilot found: sysid %d compid %d; publishing as %d/%d", dec.sysid, dec.compid, self.encoder.sysid, self.encoder.compid)
        if not self._vehicle_known:
            # An autopilot (or router) listening with udpin / tcpin only learns
            # where to send once we have sent something: announce ourselves.
            if self.master.kind in ("udpout", "tcp") and now >= self._next_hb:
                self._next_hb = now + 1.0
                self.master_out.send((self.encoder.heartbeat_msg(False, False),))
            return
        if now >= self._next_hb:
            self._next_hb = now + 1.0 / max(self.cfg.output.heartbeat_rate_hz, 0.01)
            self.out_sink.heartbeat(bool(getattr(self.estimator, "initialised", False)))
        if dec.boot != self._boot_seen:
            # the autopilot rebooted: its stream rates are back to its defaults
            self._boot_seen = dec.boot
            self._req_time = None
        n_imu = dec.accepted["imu"]
        if n_imu != self._imu_count_seen:
            self._imu_count_seen = n_imu
            self._last_imu_wall = now
        if self.cfg.link.request_streams:
            self._stream_requests(now)
        self._param_requests(now)

    def _check_master_silence(self, now: float) -> None:
        """A WARNING (not only "in nothing Hz" at INFO) when the master sends nothing."""
        limit = self.cfg.link.silence_warning_s
        m = self.master
        if limit <= 0 or self.started is None:
            return
        last = m.last_rx if m.last_rx is not None else self.started
        if not self._master_silent:
            if now - last > limit:
                self._master_silent = True
                what = "nothing received" if m.last_rx is None else "nothing more received"
                log.warning("%s from master %s for %.0f s: %s", what, m.url, now - last, _silence_hint(m))
        elif m.last_rx is not None and now - m.last_rx < 1.0:
            self._master_silent = False
            log.warning("master %s: data again", m.url)

    def _stream_requests(self, now: float) -> None:
        from mavekf.link.connections import stream_plan, stream_requests

        lc = self.cfg.link
        dec = self.decoder
        imu_flowing = self._last_imu_wall is not None and now - self._last_imu_wall < 2.0
        t = self._req_time
        if t is None or (not imu_flowing and now - t > lc.stream_request_period_s):
            mode = "interval"
        elif self._req_mode == "interval" and now - t > 2.0 and not self._interval_acks["ok"] and not imu_flowing:
            mode = "legacy"  # no ACCEPTED for SET_MESSAGE_INTERVAL: an older ArduPilot
        else:
            return
        plan = stream_plan(lc, getattr(dec, "autopilot_type", None))
        self.master_out.send(stream_requests(dec.sysid, dec.compid, plan, legacy=mode == "legacy"))
        log.info("requested streams (%s): %s", "SET_MESSAGE_INTERVAL" if mode == "interval" else "REQUEST_DATA_STREAM", ", ".join(f"{n} {r:g} Hz" for n, r in plan))
        self._req_time = now
        self._req_mode = mode

    def _param_requests(self, now: float) -> None:
        """Ask the autopilot for the parameters the estimator needs (a plane's
        airspeed calibration, ARSPD_RATIO and friends, PX4's ASPD_SCALE_1; the GPS
        lag, GPS_DELAY_MS / GPS_TYPE or EKF2_GPS_DELAY; the IMU filter, INS_GYRO_FILTER; the
        board's trim, AHRS_TRIM_X/Y/Z: mavekf/decode/autopilot_params.py)
        with PARAM_REQUEST_READ until it has answered,
        at most 5 times 3 s apart (a parameter the firmware lacks gets no answer);
        the answers reach the decoder as PARAM_VALUE like any other message."""
        dec = self.decoder
        if now < self._param_next or self._param_tries >= 5 or getattr(dec, "autopilot_type", None) is None:
            return  # (the HEARTBEAT says what to ask: ArduPilot's names or PX4's, a plane's airspeed)
        names = dec.autopilot_params.wanted_params(dec.autopilot_type, dec.fixed_wing or self.cfg.input.airspeed == "on")
        if not names:
            return
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.master_out.send([mavlink.MAVLink_param_request_read_message(dec.sysid, dec.compid, n.encode(), -1) for n in names])
        self._param_tries += 1
        self._param_next = now + 3.0
        log.debug("asked the autopilot for %s", ", ".join(names))

    def _on_ack(self, m) -> None:
        if m.command == 511 and m.get_srcSystem() == self.decoder.sysid:
            self._interval_acks["ok" if m.result == 0 else "bad"] += 1

    def request_stop(self, *_args) -> None:
        self.stop_requested = True

    def close(self) -> None:
        self.pipeline.close()
        for link in self.links:
            link.close()


def _silence_hint(link) -> str:
    if not link.up:
        return "the link is down (see above)"
    if link.kind == "serial":
        return ("check the wiring (autopilot TX to our RX, common ground), the baud rate, and that the "
                "autopilot's port speaks MAVLink (ArduPilot SERIALn_PROTOCOL = 2)")
    if link.kind == "udpin":
        return f"is the autopilot or router sending to {link.address}? (e.g. mavproxy.py --out=udpout:THIS_HOST:{link.address.rpartition(':')[2]})"
    return f"is the autopilot or router at {link.address} sending? (it may need our HEARTBEAT first)"


_PARAM_REQUESTS = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
_REQUEST_TYPES = _PARAM_REQUESTS | frozenset({"COMMAND_LONG", "COMMAND_INT", "FILE_TRANSFER_PROTOCOL", "COMMAND_ACK"})


class StatusLine:
    """One line: input rates, rejects, estimator health, our output, CPU."""

    def __init__(self, daemon: Daemon):
        self.d = daemon
        self._t = time.monotonic()
        self._recv = {}
        self._sent = {}
        try:
            import psutil

            self._proc = psutil.Process()
            self._proc.cpu_percent(None)
        except Exception:  # psutil is a dependency, but a status line must not fail
            self._proc = None

    def line(self) -> str:
        d = self.d
        now = time.monotonic()
        dt = max(now - self._t, 1e-6)
        self._t = now
        recv = dict(d.decoder.received)
        rates = {k: (v - self._recv.get(k, 0)) / dt for k, v in recv.items()}
        self._recv = recv
        short = {"RAW_IMU": "imu", "HIGHRES_IMU": "imu", "SCALED_IMU": "imu1", "SCALED_IMU2": "imu2", "SCALED_PRESSURE": "baro", "GPS_RAW_INT": "gps", "ATTITUDE": "ap_att"}
        ins = " ".join(f"{short[k]} {rates[k]:.0f}" for k in short if k in rates)
        rej = sum(d.decoder.rejected.values())
        bad = sum(link.bad_frames for link in d.links)
        rej_txt = f"rejected {rej}" + (f", bad frames {bad}" if bad else "")
        top = sorted(d.decoder.rejected.items(), key=lambda kv: -kv[1])[:3]
        if top:
            rej_txt += " (" + ", ".join(f"{k} {v}" for k, v in top) + ")"
        est = d.pipeline.last_estimate
        stale = d._last_imu_wall is None or now - d._last_imu_wall > 2.0
        if est is not None and stale:
            health = "estimator: no IMU data"
        elif est is None:
            health = "estimator: not initialised"
        else:
            h = est.health
            flags = [n for n, ok in (("att", h.attitude_ok), ("hdg", h.heading_ok), ("nav", h.navigation_ok), ("gps", h.gps_ok), ("mag", h.mag_used), ("pitot", h.airspeed_measured)) if ok]
            health = (f"est R{math.degrees(est.roll_rad):+.1f} P{math.degrees(est.pitch_rad):+.1f} Y{math.degrees(est.yaw_rad):+.0f} "
                      f"wind {math.hypot(est.wind_north_mps, est.wind_east_mps):.1f} [{' '.join(flags)}]")
        outs = "out " + ", ".join(self._output(o, dt) for o in d.outputs)
        cpu = f"cpu {self._proc.cpu_percent(None):.1f}%" if self._proc else ""
        links = "" if d.master.up else "MASTER DOWN "
        return f"{links}in {ins or 'nothing'} Hz | {rej_txt} | {health} | {outs} | {cpu}"

    def _output(self, o, dt: float) -> str:
        """``master 0.6 kB/s (att 10 wind 1)``: bytes/s and message rates on one link."""
        st = o.stream
        prev_bytes, prev_sent = self._sent.get(id(o), (0, {}))
        sent = dict(st.sent)
        self._sent[id(o)] = (st.bytes, sent)
        rate = lambda k: (sent.get(k, 0) - prev_sent.get(k, 0)) / dt  # noqa: E731
        down = "" if getattr(o.link, "up", True) else " DOWN"
        return f"{o.name}{down} {(st.bytes - prev_bytes) / dt / 1000.0:.1f} kB/s (att {rate('ATTITUDE'):.0f} wind {rate('WIND_COV') or rate('WIND'):.0f})"


def main(args) -> int:
    from mavekf.config import ConfigError, dumps_toml, load_config

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"mavekf run: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(dumps_toml(cfg, comments=True), end="")
        return 0
    setup_logging(args.log_level or cfg.logging.level, cfg.logging.file)
    master = args.master or cfg.link.master
    if not master:
        print("mavekf run: give --master URL (or [link] master in the config)", file=sys.stderr)
        return 2
    if args.status_interval is not None:
        cfg.logging.status_interval_s = args.status_interval
    if getattr(args, "estimator", None):
        from mavekf.estimation import estimator_kind

        cfg.estimator.kind = estimator_kind(args.estimator)
    outs = list(cfg.link.outs) + list(args.out)
    try:
        daemon = Daemon(cfg, master, outs)
    except (ValueError, OSError) as exc:
        print(f"mavekf run: {exc}", file=sys.stderr)
        return 2
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, daemon.request_stop)
    rc = daemon.run(args.duration)
    log.info("stopped: %s", getattr(daemon, "final_status", ""))
    return rc
