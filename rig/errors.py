"""One exception tree for rig.

Library code raises these with a message that names the object at fault (file, key, frame, limit)
and the expected and actual values; the CLI turns any :class:`RigError` into one line and exit 2 (or
the class's ``exit_code``).
"""


class RigError(Exception):
    """Base of every error a user can cause (bad file, bad value, bad bus)."""


class ConfigError(RigError, ValueError):
    """A car, plan or effect configuration is malformed or physically impossible."""


class CodecError(RigError, ValueError):
    """A CAN frame cannot be encoded or decoded (unknown id, wrong DLC, bad checksum, out of range)."""


class BusError(RigError, OSError):
    """A CAN bus cannot be opened or used (bridge not running, port in use, interface missing)."""


class BusLostError(BusError):
    """The bus went away while in use (its bridge stopped or was killed): a failure of the run, not of the
    user's input, so the CLI exits 1 (``exit_code``) with the one line."""

    exit_code = 1


class PlanError(RigError, ValueError):
    """A test plan is invalid or would exceed an actuator limit."""


class SessionReadError(RigError, OSError):
    """A session or log file cannot be read (not MCAP, empty, truncated beyond use)."""
