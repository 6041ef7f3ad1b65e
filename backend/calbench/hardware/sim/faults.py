"""Faults a test or a demo injects into a simulated module, on request.

A `SimFaults` is shared by the simulated arm and cameras of one module. Each fault is armed by a
method call and is consumed by the adapter that meets it: a camera that drops the next frames
(its `capture` raises HardwareError), a robot that disconnects part-way through its next move
(and stays disconnected until `reconnect`), and a joint that is stuck (it does not move, and the
move ends with a HardwareError naming the joint, as a real controller's following-error alarm).
"""

from __future__ import annotations

import threading

from calbench.errors import HardwareError, InvalidInputError


class SimFaults:
    """The armed faults of one simulated module; safe to arm from another thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frames_to_drop = 0
        self._disconnect_fraction: float | None = None
        self._disconnected = False
        self.stuck_joint: int | None = None

    def drop_frames(self, n: int = 1) -> None:
        """Make the next `n` captures fail with HardwareError."""
        if n < 0:
            raise InvalidInputError(f"the number of frames to drop must be >= 0, got {n}")
        with self._lock:
            self._frames_to_drop = int(n)

    def disconnect_mid_move(self, fraction: float = 0.5) -> None:
        """Make the robot disconnect after `fraction` (0..1) of its next move's duration."""
        if not 0.0 <= fraction <= 1.0:
            raise InvalidInputError(f"fraction of the move must be within 0..1, got {fraction}")
        with self._lock:
            self._disconnect_fraction = float(fraction)

    def stick_joint(self, index: int | None) -> None:
        """Make joint `index` (0-based) stuck where it is; None frees it."""
        with self._lock:
            self.stuck_joint = None if index is None else int(index)

    def reconnect(self) -> None:
        """Bring a disconnected robot back (a technician replugging the cable)."""
        with self._lock:
            self._disconnected = False

    def clear(self) -> None:
        """Disarm every fault and reconnect."""
        with self._lock:
            self._frames_to_drop = 0
            self._disconnect_fraction = None
            self._disconnected = False
            self.stuck_joint = None

    def check_frame(self, camera: str) -> None:
        """Consume one armed frame drop, raising HardwareError for it."""
        with self._lock:
            if self._frames_to_drop <= 0:
                return
            self._frames_to_drop -= 1
        raise HardwareError(f"simulated camera '{camera}' dropped a frame (no image received)")

    def check_connected(self, robot: str) -> None:
        """Raise HardwareError while the robot is disconnected."""
        with self._lock:
            disconnected = self._disconnected
        if disconnected:
            raise HardwareError(
                f"simulated robot '{robot}' is disconnected; check the cable and reconnect"
            )

    def take_disconnect_fraction(self) -> float | None:
        """The armed disconnect point of the next move (fraction of its duration), consumed."""
        with self._lock:
            fraction, self._disconnect_fraction = self._disconnect_fraction, None
            return fraction

    def mark_disconnected(self) -> None:
        with self._lock:
            self._disconnected = True
