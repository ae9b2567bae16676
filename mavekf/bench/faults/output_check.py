"""What the daemon would publish, checked: a pipeline sink for the fault benchmark.

Every estimate is encoded and packed as the daemon publishes it (ATTITUDE,
GLOBAL_POSITION_INT, WIND, WIND_COV, ESTIMATOR_STATUS) and every float on
the wire checked (NaN only where the message's definition says "NaN if
unknown", ``si_to_mavlink.nonfinite_fields``); a NaN in an estimate field whose health flag claims it
valid (``attitude_ok``, ``heading_ok``, ``navigation_ok``) is counted too.
Outputs the encoder skips because a quantity is not known yet (right after
a reset) are counted in ``skipped``, not failed. Recording the estimates is
:class:`mavekf.evaluation.Recorder`'s job; this sink only checks.
"""

from __future__ import annotations

import math

from mavekf.pipeline import Sink

# (field, health flag that claims it valid): a NaN there while the flag is
# set is an estimator fault even though the encoder would skip it (the wind
# is NaN wherever it is not estimated, navigation_ok or not: samples.Estimate)
CLAIMS = (("roll_rad", "attitude_ok"), ("pitch_rad", "attitude_ok"), ("yaw_rad", "heading_ok"),
          ("lat_deg", "navigation_ok"), ("lon_deg", "navigation_ok"), ("north_m", "navigation_ok"),
          ("east_m", "navigation_ok"), ("groundspeed_mps", "navigation_ok"), ("course_rad", "navigation_ok"))
MAX_EXAMPLES = 5


def _finite(v: float) -> bool:
    return v == v and abs(v) != math.inf


class OutputCheck(Sink):
    def __init__(self):
        from mavekf.publish.si_to_mavlink import MavlinkEncoder, nonfinite_fields

        self._nonfinite_fields = nonfinite_fields
        self._enc = MavlinkEncoder()
        self.nonfinite_claimed_valid = 0
        self.nonfinite_published = 0
        self.publish_errors = 0
        self.examples: list = []
        """(log time, field, what) of the first few failures."""

    @property
    def skipped(self) -> dict:
        """Messages the encoder skipped because a quantity was unknown, by type."""
        return dict(self._enc.skipped)

    def _example(self, *ex) -> None:
        if len(self.examples) < MAX_EXAMPLES:
            self.examples.append(ex)

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        h = est.health
        for name, flag in CLAIMS:
            if not _finite(getattr(est, name)) and getattr(h, flag):
                self.nonfinite_claimed_valid += 1
                self._example(log_time_s, name, "claimed valid by " + flag)
        enc, nonfinite_fields = self._enc, self._nonfinite_fields
        try:
            msgs = (enc.attitude_msg(est, boot_time_s), enc.global_position_msg(est, boot_time_s),
                    enc.wind_msg(est), enc.wind_cov_msg(est, boot_time_s), enc.estimator_status_msg(est, boot_time_s))
            for m in msgs:
                if m is None:
                    continue
                enc.pack(m)
                for f in nonfinite_fields(m):  # NaN where the definition says "NaN if unknown" is no error
                    self.nonfinite_published += 1
                    self._example(log_time_s, f"{m._type}.{f}", "published")
        except Exception as exc:  # a publishing crash is a crash
            self.publish_errors += 1
            self._example(log_time_s, "publish", f"{type(exc).__name__}: {exc}")
