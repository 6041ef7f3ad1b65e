"""The one exception hierarchy of calbench.

Every error a user can cause or meet is one of these, with a message a technician can act on.
The command line turns them into exit status 2 and one line on stderr; the API into a 4xx
response carrying the same message.

    CalbenchError
    ├── InvalidInputError     malformed or inconsistent input (shapes, formats, NaN, files)
    ├── DegenerateDataError   well-formed data that cannot determine the answer
    ├── HardwareError         a robot or camera failed, disconnected or is not connected
    │   └── LimitError        a command outside the joint limits or the reach, refused before motion
    └── SolverError           the solver failed to converge or produced an unusable result
"""

from __future__ import annotations


class CalbenchError(Exception):
    """Base of every calbench error."""


class InvalidInputError(CalbenchError, ValueError):
    """The input is malformed: wrong shape, unknown format version, NaN, unreadable file."""


class DegenerateDataError(CalbenchError):
    """The input is well-formed but cannot determine the requested quantity."""


class HardwareError(CalbenchError):
    """A robot or camera failed, disconnected, timed out or is not connected."""


class LimitError(HardwareError):
    """A target outside the joint limits or the reach; refused before any motion."""


class SolverError(CalbenchError):
    """A solver did not converge or produced an unusable result."""
