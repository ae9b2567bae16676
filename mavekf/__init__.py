"""mavekf: a MAVLink companion-computer state estimator (three-stage cascaded EKF)."""

__version__ = "0.1.0"
