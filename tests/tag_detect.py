"""The tests' check that the target's tags are real AprilTags: what OpenCV's detector finds in a frame."""

from __future__ import annotations

import cv2
import numpy as np

from acemsl.sim.tags import _dictionary


def detect_tags(image_rgb: np.ndarray) -> list[int]:
    """Ids of the tag36h11 markers that OpenCV's AprilTag-capable detector finds in an RGB image."""
    grey = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    detector = cv2.aruco.ArucoDetector(_dictionary(), params)
    _, ids, _ = detector.detectMarkers(grey)
    return [] if ids is None else sorted(int(i) for i in ids.ravel())
