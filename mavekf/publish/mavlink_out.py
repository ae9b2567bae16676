"""Our estimates onto the MAVLink network: the live sink of ``mavekf run``.

:class:`MavlinkOutSink` is a pipeline :class:`~mavekf.pipeline.Sink`. Every link
we publish on is an :class:`Output`: its own :class:`~mavekf.publish.si_to_mavlink.MavlinkStream`
(so each link has a gapless sequence of its own, and receivers count no loss)
and its own rate profile (``[output] master_profile`` / ``out_profile``: light
to the autopilot, which routes what we send it on to every other link, full to
a ground station). For each estimate the sink builds each due message once
(ATTITUDE, ATTITUDE_QUATERNION, WIND, WIND_COV, GLOBAL_POSITION_INT,
ESTIMATOR_STATUS) and each output packs and writes the ones its profile wants,
in one write. MAV_CMD_EXTERNAL_WIND_ESTIMATE goes to the autopilot's link only.
Events become STATUSTEXT as :class:`~mavekf.publish.statustext.StatusTextPolicy`
decides (initialised, degraded, recovered: once each). The daemon calls :meth:`MavlinkOutSink.heartbeat` at
1 Hz on the wall clock (a HEARTBEAT must flow even when the autopilot is silent).

:class:`RequestHandler` answers what routers and ground stations send *to us*
(target = our sysid and compid, or broadcast where the protocol means it), on
the link the request came in on:
MAV_CMD_REQUEST_MESSAGE for the messages we publish → that message + ACCEPTED;
any other COMMAND_LONG / COMMAND_INT addressed to us → COMMAND_ACK UNSUPPORTED;
FILE_TRANSFER_PROTOCOL to us → NAK "unknown command" (we serve no files).
Parameter requests are answered by :mod:`mavekf.publish.params` (read-only).
Nothing else is ever acted on: no command changes what the daemon does.
"""

from __future__ import annotations

import logging
import math

from mavekf.pipeline import ATTITUDE, POSITION, STATUS, WIND, Sink
from mavekf.publish.si_to_mavlink import MavlinkEncoder
from mavekf.publish.statustext import StatusTextPolicy

log = logging.getLogger("mavekf.publish")

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_CMD_REQUEST_MESSAGE = 512
FTP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7


# what a profile can carry: (message name, the pipeline's due bit, profile field,
# [output] switch, [output] rate field)
_KINDS = (
    ("ATTITUDE", ATTITUDE, "attitude_rate_hz", "attitude", "attitude_rate_hz"),
    ("ATTITUDE_QUATERNION", ATTITUDE, "attitude_quaternion_rate_hz", "attitude_quaternion", "attitude_rate_hz"),
    ("WIND", WIND, "wind_rate_hz", "wind", "wind_rate_hz"),
    ("WIND_COV", WIND, "wind_cov_rate_hz", "wind_cov", "wind_rate_hz"),
    ("GLOBAL_POSITION_INT", POSITION, "position_rate_hz", "global_position", "position_rate_hz"),
    ("ESTIMATOR_STATUS", STATUS, "status_rate_hz", "estimator_status", "status_rate_hz"),
)


class Output:
    """One link we publish on: its stream (sequence numbers), its profile, its counters.

    ``link`` is anything with ``write(bytes)`` (a :class:`~mavekf.link.connections.Link`).
    The profile's rates thin out the pipeline's schedule per message, on the
    autopilot's clock (so a replay would thin out the same way).
    """

    def __init__(self, link, stream, profile, output_config, name: str = "", profile_name: str = "", to_autopilot: bool = False):
        self.link = link
        self.stream = stream
        self.name = name or getattr(link, "url", "link")
        self.profile = profile
        self.profile_name = profile_name
        self.to_autopilot = to_autopilot
        """The autopilot's own link: MAV_CMD_EXTERNAL_WIND_ESTIMATE goes here only."""
        self.statustext = bool(profile.statustext and output_config.statustext)
        plan = []
        for name_, bit, pfield, switch, rate_field in _KINDS:
            rate = getattr(profile, pfield)
            full_rate = getattr(output_config, rate_field)
            if not getattr(output_config, switch) or (rate is not None and rate <= 0.0) or full_rate <= 0.0:
                continue
            # 0.9: tolerate the schedule's jitter (10 Hz out of 50 Hz estimates is every 5th)
            period = 0.0 if rate is None or rate >= full_rate else 0.9 / rate
            plan.append((name_, bit, period))
        self.plan = tuple(plan)
        self._last = {name_: -math.inf for name_, _, _ in plan}
        self.write_failures = 0

    def due(self, due_bits: int, t: float) -> list:
        """Names of the messages this output sends for an estimate at autopilot time ``t``."""
        out = []
        last = self._last
        for name, bit, period in self.plan:
            if due_bits & bit:
                lt = last[name]
                if t - lt >= period or t < lt:  # t < lt: the autopilot rebooted
                    last[name] = t
                    out.append(name)
        return out

    def send(self, msgs) -> None:
        """Pack ``msgs`` on this link's stream and write them in one go (one UDP datagram)."""
        pack = self.stream.pack
        data = b"".join(pack(m) for m in msgs if m is not None)
        if data and self.link.write(data) is False:
            self.write_failures += 1

    @property
    def bytes_sent(self) -> int:
        return self.stream.bytes


class MavlinkOutSink(Sink):
    """Publishes estimates on every :class:`Output` in ``outputs``, each at its profile's rates."""

    def __init__(self, encoder: MavlinkEncoder, outputs: list, output_config=None, autopilot_target=None):
        from mavekf.config import OutputConfig

        self.enc = encoder
        self.outputs = list(outputs)
        self.cfg = output_config or OutputConfig()
        self.autopilot_target = autopilot_target  # (sysid, compid) for MAV_CMD_EXTERNAL_WIND_ESTIMATE
        self.last_estimate = None
        self.last_time_s = None
        self._next_ext_wind = 0.0
        self.statustexts = 0
        self.statustext_policy = StatusTextPolicy()

    @property
    def bytes_out(self) -> int:
        return sum(o.bytes_sent for o in self.outputs)

    def broadcast(self, msg) -> None:
        """``msg`` on every output (HEARTBEAT)."""
        if msg is None:
            return
        for o in self.outputs:
            o.send((msg,))

    def _build(self, name, est, t):
        # wire=True: framed and sent, never read (no pymavlink object built)
        enc = self.enc
        if name == "ATTITUDE":
            return enc.attitude_msg(est, t, True)
        if name == "ATTITUDE_QUATERNION":
            return enc.attitude_quaternion_msg(est, t, True)
        if name == "WIND":
            return enc.wind_msg(est, True)
        if name == "WIND_COV":
            return enc.wind_cov_msg(est, t, True)
        if name == "GLOBAL_POSITION_INT":
            return enc.global_position_msg(est, t, True)
        return enc.estimator_status_msg(est, t, True)

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.last_estimate = est
        self.last_time_s = boot_time_s
        c = self.cfg
        built: dict = {}
        if due & WIND:
            self.enc.observe_wind(est, boot_time_s)
        if c.statustext:
            lines = self.statustext_policy.on_health(est.health)
            if lines:
                self._statustexts(lines)
        ext_wind = None
        if (due & WIND and c.external_wind_estimate and self.autopilot_target and boot_time_s >= self._next_ext_wind
                and est.health.navigation_ok):
            self._next_ext_wind = boot_time_s + c.external_wind_period_s
            ext_wind = self.enc.external_wind_msg(est, *self.autopilot_target)
        for o in self.outputs:
            names = o.due(due, boot_time_s)
            msgs = []
            for name in names:
                m = built.get(name, built)
                if m is built:  # each message is built once, whichever outputs want it
                    m = built[name] = self._build(name, est, boot_time_s)
                msgs.append(m)
            if ext_wind is not None and o.to_autopilot:
                msgs.append(ext_wind)
            if msgs:
                # everything due now leaves in one write per link (one UDP datagram)
                o.send(msgs)

    def on_event(self, text, severity, log_time_s):
        if self.cfg.statustext:
            self._statustexts(self.statustext_policy.on_event(text, severity))

    def _statustexts(self, lines) -> None:
        for text, severity in lines:
            self.statustexts += 1
            msgs = self.enc.statustext_msgs(text, severity)
            for o in self.outputs:
                if o.statustext:
                    o.send(msgs)

    def heartbeat(self, initialised: bool) -> None:
        self.enc.refresh_signing_clock()
        est = self.last_estimate
        healthy = est is not None and est.health.attitude_ok
        self.broadcast(self.enc.heartbeat_msg(initialised, healthy))

    def message_by_id(self, msg_id: int):
        """The message we publish with this id, built from the latest estimate (or None)."""
        enc, est, t = self.enc, self.last_estimate, self.last_time_s
        if msg_id == 0:
            return enc.heartbeat_msg(est is not None)
        if est is None:
            return None
        return {
            30: lambda: enc.attitude_msg(est, t),
            31: lambda: enc.attitude_quaternion_msg(est, t),
            33: lambda: enc.global_position_msg(est, t),
            168: lambda: enc.wind_msg(est),
            230: lambda: enc.estimator_status_msg(est, t),
            231: lambda: enc.wind_cov_msg(est, t),
        }.get(msg_id, lambda: None)()


SUPPORTED_REQUESTS = frozenset({0, 30, 31, 33, 168, 230, 231})


class RequestHandler:
    """Answers requests addressed to our component; see the module docstring."""

    def __init__(self, sink: MavlinkOutSink):
        self.sink = sink
        self.handled: dict = {}

    def _count(self, key: str) -> None:
        self.handled[key] = self.handled.get(key, 0) + 1

    def handle(self, msg, reply) -> None:
        """Answer ``msg`` if it is addressed to us; ``reply`` is the :class:`Output`
        it came in on (answers go back on that link, in its sequence)."""
        t = msg._type
        if t not in ("COMMAND_LONG", "COMMAND_INT", "FILE_TRANSFER_PROTOCOL"):
            return
        enc = self.sink.enc
        ts, tc = msg.target_system, getattr(msg, "target_component", 0)
        if ts not in (0, enc.sysid):
            return
        if t == "FILE_TRANSFER_PROTOCOL":
            if tc != enc.compid:
                return
            self._count("ftp_nak")
            payload = list(msg.payload)
            seq = payload[0] | payload[1] << 8
            req_opcode = payload[3]
            nak = [0] * 251
            seq += 1
            nak[0], nak[1] = seq & 0xFF, (seq >> 8) & 0xFF
            nak[2] = payload[2]  # session
            nak[3] = FTP_NAK
            nak[4] = 1  # size of data
            nak[5] = req_opcode
            nak[12] = FTP_ERR_UNKNOWN_COMMAND
            from pymavlink.dialects.v20 import ardupilotmega as mavlink

            self._reply(reply, mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), nak))
            return
        if tc != enc.compid:
            return  # broadcast commands (target_component 0) are the autopilot's business
        cmd = msg.command
        if cmd == MAV_CMD_REQUEST_MESSAGE and t == "COMMAND_LONG":
            msg_id = int(msg.param1) if math.isfinite(msg.param1) else -1
            reply_msg = self.sink.message_by_id(msg_id) if msg_id in SUPPORTED_REQUESTS else None
            if reply_msg is not None:
                self._reply(reply, reply_msg)
                result = MAV_RESULT_ACCEPTED
            else:
                result = MAV_RESULT_UNSUPPORTED if msg_id not in SUPPORTED_REQUESTS else MAV_RESULT_DENIED
            self._count(f"request_message_{msg_id}")
        else:
            result = MAV_RESULT_UNSUPPORTED
            self._count(f"command_{cmd}")
        self._reply(reply, enc.command_ack_msg(cmd, result, msg.get_srcSystem(), msg.get_srcComponent()))

    def _reply(self, output, msg) -> None:
        if msg is None or output is None:
            return
        output.send((msg,))
