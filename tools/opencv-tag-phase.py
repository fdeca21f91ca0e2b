#!/usr/bin/env python3
"""OpenCV's AprilTag corner refinement on an axis-aligned tag, against the
edges' sub-pixel phase, with no servo image involved (issue 23).

A tag36h11 tag (ID 0, 88.9 px black square, as `apriltag`'s taught view has)
is drawn axis-aligned at ten times the resolution and averaged down, so every
pixel holds its exact area coverage; its left and top edges lie `phase` px
past a pixel centre (servo's convention: pixel i covers [i - 0.5, i + 0.5]).
OpenCV's ArUco detector (tag36h11, `CORNER_REFINE_APRILTAG`) then reads the
corners, which are compared with the exact ones. `tools/opencv-check.py`'s
module docs cite the table this prints.

    tools/opencv-tag-phase.py
"""

import cv2
import numpy as np

SUPERSAMPLING = 10
PLATE, BLACK = 225, 20


def axis_aligned_tag(phase: float, side_px: float = 88.9) -> tuple[np.ndarray, np.ndarray]:
    """A 640 x 480 image of the tag and its exact corners."""
    s = SUPERSAMPLING
    fine = np.full((480 * s, 640 * s), PLATE, np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    cells = cv2.aruco.generateImageMarker(dictionary, 0, 8, borderBits=1)
    n = round(side_px * s)
    tag = np.where(cv2.resize(cells, (n, n), interpolation=cv2.INTER_NEAREST) > 0, PLATE, BLACK)
    origin = 200 + phase
    first = round((origin + 0.5) * s)  # fine pixel k covers [k / s - 0.5, (k + 1) / s - 0.5]
    fine[first : first + n, first : first + n] = tag
    image = np.round(fine.reshape(480, s, 640, s).mean(axis=(1, 3))).astype(np.uint8)
    side = n / s
    corners = origin + np.array([[0, 0], [side, 0], [side, side], [0, side]])
    return image, corners


def main() -> None:
    print("| quad sigma | phase (px) | corner error, median (px) | max (px) |")
    print("| --- | --- | --- | --- |")
    for sigma in [0.0, 0.8]:
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
        parameters.aprilTagQuadSigma = sigma
        detector = cv2.aruco.ArucoDetector(
            cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), parameters
        )
        for phase in [0.0, 0.1, 0.2, 0.28, 0.4, 0.5]:
            image, truth = axis_aligned_tag(phase)
            found, _, _ = detector.detectMarkers(image)
            corners = found[0].reshape(4, 2) - 0.5  # OpenCV's pixel centres at (i + 0.5, j + 0.5)
            errors = [np.min(np.linalg.norm(corners - corner, axis=1)) for corner in truth]
            print(f"| {sigma} | {phase} | {np.median(errors):.3f} | {np.max(errors):.3f} |")


if __name__ == "__main__":
    main()
