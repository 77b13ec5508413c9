"""One exception tree for rig.

Library code raises these with a message that names the object at fault (file, key, frame, limit)
and the expected and actual values; the CLI turns any :class:`RigError` into one line and exit 2.
"""


class RigError(Exception):
    """Base of every error a user can cause (bad file, bad value, bad bus)."""


class ConfigError(RigError, ValueError):
    """A car, plan or effect configuration is malformed or physically impossible."""


class CodecError(RigError, ValueError):
    """A CAN frame cannot be encoded or decoded (unknown id, wrong DLC, bad checksum, out of range)."""


class BusError(RigError, OSError):
    """A CAN bus cannot be opened or used (bridge not running, port in use, interface missing)."""


class PlanError(RigError, ValueError):
    """A test plan is invalid or would exceed an actuator limit."""


class SessionReadError(RigError, OSError):
    """A session or log file cannot be read (not MCAP, empty, truncated beyond use)."""
