"""The `basler` adapter: a stereo pair of Basler GigE/USB3 cameras through pypylon (optional).

pypylon is an optional extra (`pip install calbench[basler]`) imported only when a Basler rig
is opened. Both cameras are opened by serial number and grab with `RetrieveResult` under a
timeout; a missing camera, a timeout or a failed grab raises HardwareError naming the camera.
Hardware triggering (wire both cameras to one trigger line) is configured with
`trigger_source` (e.g. "Line1"); without it the cameras run free and a frame pairs the two
newest images. Not tested against hardware in this repository.

Settings: left, right (serial numbers, required), timeout_s (2.0), exposure_us (optional) and
trigger_source (optional). Images are converted to BGR8 whatever the sensor format.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from calbench.errors import HardwareError, InvalidInputError
from calbench.hardware.protocols import StereoFrame
from calbench.hardware.registry import setting

NAME = "basler"


def _pylon() -> Any:
    try:
        from pypylon import pylon
    except ImportError as exc:
        raise HardwareError(
            "the basler adapter needs pypylon: install calbench[basler] (pip install pypylon)"
        ) from exc
    return pylon


class BaslerStereoCamera:
    """A StereoCamera over two Basler cameras identified by serial number."""

    def __init__(
        self,
        left: str,
        right: str,
        *,
        timeout_s: float = 2.0,
        exposure_us: float | None = None,
        trigger_source: str | None = None,
    ) -> None:
        pylon = _pylon()
        self._pylon = pylon
        self._timeout_ms = int(1000 * timeout_s)
        self._lock = threading.Lock()
        self._labels = (f"left camera (serial {left})", f"right camera (serial {right})")
        factory = pylon.TlFactory.GetInstance()
        devices = {d.GetSerialNumber(): d for d in factory.EnumerateDevices()}
        self._cameras = []
        for label, serial in zip(self._labels, (left, right), strict=True):
            if serial not in devices:
                raise HardwareError(
                    f"Basler {label} is not connected; found serials {sorted(devices) or 'none'}"
                )
            cam = pylon.InstantCamera(factory.CreateDevice(devices[serial]))
            cam.Open()
            if exposure_us is not None:
                cam.ExposureTime.SetValue(float(exposure_us))
            if trigger_source:
                cam.TriggerMode.SetValue("On")
                cam.TriggerSource.SetValue(trigger_source)
            cam.StartGrabbing(pylon.GrabStrategy_LatestImageOnly)
            self._cameras.append(cam)
        self._converter = pylon.ImageFormatConverter()
        self._converter.OutputPixelFormat = pylon.PixelType_BGR8packed
        w = int(self._cameras[0].Width.GetValue())
        h = int(self._cameras[0].Height.GetValue())
        self.image_size = (w, h)

    def _grab(self, i: int) -> np.ndarray:
        try:
            result = self._cameras[i].RetrieveResult(
                self._timeout_ms, self._pylon.TimeoutHandling_ThrowException
            )
        except Exception as exc:  # noqa: BLE001 (pylon raises its own exception types)
            raise HardwareError(f"Basler {self._labels[i]}: no image ({exc})") from exc
        try:
            if not result.GrabSucceeded():
                raise HardwareError(
                    f"Basler {self._labels[i]}: grab failed ({result.GetErrorDescription()})"
                )
            return np.array(self._converter.Convert(result).GetArray(), dtype=np.uint8)
        finally:
            result.Release()

    def capture(self) -> StereoFrame:
        """One image from each camera; t on the monotonic clock (s)."""
        with self._lock:
            left = self._grab(0)
            t = time.monotonic()
            right = self._grab(1)
            return StereoFrame(left=left, right=right, t=(t + time.monotonic()) / 2)

    def close(self) -> None:
        for cam in self._cameras:
            cam.StopGrabbing()
            cam.Close()


def open_adapter(role: str, settings: Mapping[str, Any]) -> BaslerStereoCamera:
    """The `basler` entry point: role "camera" only; settings in the module docstring."""
    if role != "camera":
        raise InvalidInputError(f"the {NAME} adapter offers the role 'camera', not {role!r}")
    return BaslerStereoCamera(
        setting(settings, "left", str, adapter=NAME),
        setting(settings, "right", str, adapter=NAME),
        timeout_s=setting(settings, "timeout_s", float, 2.0, adapter=NAME),
        exposure_us=setting(settings, "exposure_us", float, None, adapter=NAME),
        trigger_source=setting(settings, "trigger_source", str, None, adapter=NAME),
    )
