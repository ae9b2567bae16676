"""Our estimates onto the MAVLink network: the live sink of ``mavekf run``.

:class:`MavlinkOutSink` is a pipeline :class:`~mavekf.pipeline.Sink`: for each
estimate that is due it packs ATTITUDE (+ ATTITUDE_QUATERNION), WIND + WIND_COV,
GLOBAL_POSITION_INT and ESTIMATOR_STATUS once with :class:`MavlinkEncoder` and
writes the same bytes to the master link and to every ``--out``. Events become
STATUSTEXT. The daemon calls :meth:`MavlinkOutSink.heartbeat` at 1 Hz on the wall
clock (a HEARTBEAT must flow even when the autopilot is silent).

:class:`RequestHandler` answers what routers and ground stations send *to us*
(target = our sysid and compid, or broadcast where the protocol means it):
MAV_CMD_REQUEST_MESSAGE for the messages we publish → that message + ACCEPTED;
any other COMMAND_LONG / COMMAND_INT addressed to us → COMMAND_ACK UNSUPPORTED;
FILE_TRANSFER_PROTOCOL to us → NAK "unknown command" (we serve no files).
PARAM_REQUEST_* get no answer: we have no MAVLink parameters (the TOML file is
our configuration), and a component without parameters stays silent. Nothing
else is ever acted on: no command changes what the daemon does.
"""

from __future__ import annotations

import logging
import math

from mavekf.pipeline import ATTITUDE, POSITION, STATUS, WIND, Sink
from mavekf.publish.si_to_mavlink import MavlinkEncoder

log = logging.getLogger("mavekf.publish")

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_CMD_REQUEST_MESSAGE = 512
FTP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7


class MavlinkOutSink(Sink):
    """Publishes estimates on every link in ``links`` (objects with ``write(bytes)``)."""

    def __init__(self, encoder: MavlinkEncoder, links: list, output_config=None, autopilot_target=None):
        from mavekf.config import OutputConfig

        self.enc = encoder
        self.links = links
        self.cfg = output_config or OutputConfig()
        self.autopilot_target = autopilot_target  # (sysid, compid) for MAV_CMD_EXTERNAL_WIND_ESTIMATE
        self.last_estimate = None
        self.last_time_s = None
        self._next_ext_wind = 0.0
        self.bytes_out = 0
        self.statustexts = 0
        self._batch = None

    def send(self, msg) -> None:
        if msg is None:
            return
        data = self.enc.pack(msg)
        if self._batch is not None:
            self._batch.append(data)
            return
        self.bytes_out += len(data)
        for link in self.links:
            link.write(data)

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        # everything due now leaves in one write per link (one UDP datagram: half
        # the system calls of ATTITUDE + ATTITUDE_QUATERNION sent separately)
        self._batch = []
        try:
            self._estimate(est, due, boot_time_s)
        finally:
            batch, self._batch = self._batch, None
        if batch:
            data = b"".join(batch)
            self.bytes_out += len(data)
            for link in self.links:
                link.write(data)

    def _estimate(self, est, due, boot_time_s):
        c = self.cfg
        enc = self.enc
        self.last_estimate = est
        self.last_time_s = boot_time_s
        if due & ATTITUDE:
            if c.attitude:
                self.send(enc.attitude_msg(est, boot_time_s))
            if c.attitude_quaternion:
                self.send(enc.attitude_quaternion_msg(est, boot_time_s))
        if due & WIND:
            if c.wind:
                self.send(enc.wind_msg(est))
            if c.wind_cov:
                self.send(enc.wind_cov_msg(est, boot_time_s))
            if c.external_wind_estimate and self.autopilot_target and boot_time_s >= self._next_ext_wind and est.health.navigation_ok:
                self._next_ext_wind = boot_time_s + c.external_wind_period_s
                self.send(enc.external_wind_msg(est, *self.autopilot_target))
        if due & POSITION and c.global_position:
            self.send(enc.global_position_msg(est, boot_time_s))
        if due & STATUS and c.estimator_status:
            self.send(enc.estimator_status_msg(est, boot_time_s))

    def on_event(self, text, severity, log_time_s):
        if self.cfg.statustext:
            self.statustexts += 1
            for msg in self.enc.statustext_msgs(text, severity):
                self.send(msg)

    def heartbeat(self, initialised: bool) -> None:
        self.enc.refresh_signing_clock()
        est = self.last_estimate
        healthy = est is not None and est.health.attitude_ok
        self.send(self.enc.heartbeat_msg(initialised, healthy))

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

    def handle(self, msg, reply_link) -> None:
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

            self._reply(reply_link, mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), nak))
            return
        if tc != enc.compid:
            return  # broadcast commands (target_component 0) are the autopilot's business
        cmd = msg.command
        if cmd == MAV_CMD_REQUEST_MESSAGE and t == "COMMAND_LONG":
            msg_id = int(msg.param1) if math.isfinite(msg.param1) else -1
            reply = self.sink.message_by_id(msg_id) if msg_id in SUPPORTED_REQUESTS else None
            if reply is not None:
                self._reply(reply_link, reply)
                result = MAV_RESULT_ACCEPTED
            else:
                result = MAV_RESULT_UNSUPPORTED if msg_id not in SUPPORTED_REQUESTS else MAV_RESULT_DENIED
            self._count(f"request_message_{msg_id}")
        else:
            result = MAV_RESULT_UNSUPPORTED
            self._count(f"command_{cmd}")
        self._reply(reply_link, enc.command_ack_msg(cmd, result, msg.get_srcSystem(), msg.get_srcComponent()))

    def _reply(self, link, msg) -> None:
        if msg is None or link is None:
            return
        link.write(self.sink.enc.pack(msg))
