#!/usr/bin/env python3
"""An external check of servo's rendered images: OpenCV finds the markers and
the AprilTags in `servo render` PNGs where the truth says they are.

For each view (a scenario at a pose), `servo render --ideal --png P
--markers-json J` writes the renderer's image and each marker's colour, exact
image centroid and area through the true lens. Here OpenCV alone locates each
marker: a pixel's coverage by the marker is its colour unmixed between the
plate's and the marker's (rejected where that mix does not explain the pixel,
as on a link or the background), `cv2.connectedComponentsWithStats` finds the
marker's blob, and `cv2.moments` of the coverage around it gives the centroid.
A marker whose blob touches the border, or whose coverage area is more than 2%
off the true area (a link hides part of it), is left out and counted.

Tags (the `apriltag` scenario's views): OpenCV's ArUco detector with its
tag36h11 dictionary and AprilTag corner refinement finds them; each true
corner is matched to the nearest corner OpenCV gives its ID (OpenCV draws
tag36h11 turned by 180 degrees against the reference library, so its corner
numbering differs), OpenCV's pixel centres moved from (i + 0.5, j + 0.5) to
servo's (i, j). The detector runs with `aprilTagQuadSigma = 0.8`, the blur the
AprilTag library's own documentation suggests for its quad search ("very
noisy images benefit from non-zero values (e.g. 0.8)"): with OpenCV's default
(no blur) the median over the same views is 0.116 px, with 0.8 0.078 px. Both
leave the taught view at about 0.32 px: its tags' edges lie along the pixel
rows and columns, and OpenCV's edge refinement then errs with the edge's
sub-pixel phase (0.01 px for the tags whose edges fall on a pixel boundary,
0.22-0.36 px for those 0.28 px off it, on one image and one renderer), where
oblique edges average the phase out. It does so on a tag drawn without servo
too (`tools/opencv-tag-phase.py`: 0.10-0.65 px with the phase,
docs/research/apriltag-detectors.md). The reference library reads servo's
images to 0.05-0.07 px (docs/vision-apriltag.md).

    tools/opencv-check.py SERVO [--max-median-px 0.1] [--min-markers 40] [--max-tag-median-px 0.1] [--out DIR]

Prints the median, 95th percentile and maximum distance between OpenCV's
centroid and the truth, and exits 1 when the median exceeds the bound or
fewer markers than asked were compared (a marker whose exact centroid lies
outside the image is not in that view).
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

PLATE = np.array([225.0, 225.0, 225.0])
# (scenario, --at): the taught view, the start, and views along the run.
VIEWS = [
    ("rendered", "desired"),
    ("rendered", "initial"),
    ("rendered", "2.0"),
    ("rendered", "6.0"),
    ("rendered", "12.0"),
    ("calibration-error", "desired"),
    ("calibration-error", "initial"),
    ("calibration-error", "4.0"),
]
TAG_VIEWS = [("apriltag", at) for at in ["desired", "initial", "1.0", "2.0", "4.0", "6.0", "10.0"]]
# The AprilTag library's suggested quad blur for noisy images (module docs).
QUAD_SIGMA = 0.8


def render(servo: str, scenario: str, at: str, out: Path) -> tuple[np.ndarray, dict]:
    stem = out / f"{scenario}-{at}"
    png, markers = stem.with_suffix(".png"), stem.with_suffix(".json")
    subprocess.run(
        [servo, "render", scenario, "--at", at, "--ideal", "--png", str(png), "--markers-json", str(markers)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    image = cv2.imread(str(png), cv2.IMREAD_COLOR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float64), json.loads(markers.read_text())


def coverage(image: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Per pixel, the share `a` of `colour` in `PLATE + a (colour - PLATE)`, 0 where
    that mix is more than 12 DN from the pixel."""
    towards = colour - PLATE
    a = np.clip(((image - PLATE) @ towards) / (towards @ towards), 0.0, 1.0)
    residual = np.linalg.norm(image - (PLATE + a[..., None] * towards), axis=-1)
    a[residual > 12.0] = 0.0
    return a.astype(np.float32)


def locate(image: np.ndarray, marker: dict) -> tuple[np.ndarray | None, str]:
    a = coverage(image, np.array(marker["colour"], dtype=np.float64))
    count, labels, stats, _ = cv2.connectedComponentsWithStats((a > 0.5).astype(np.uint8), connectivity=8)
    if count < 2:
        return None, "missing"
    blob = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h = (int(v) for v in stats[blob, :4])
    height, width = a.shape
    if x == 0 or y == 0 or x + w == width or y + h == height:
        return None, "at the border"
    x0, y0 = max(x - 2, 0), max(y - 2, 0)
    window = a[y0 : y + h + 2, x0 : x + w + 2]
    moments = cv2.moments(window)
    if abs(moments["m00"] / marker["area_px"] - 1.0) > 0.02:
        return None, "partly hidden"
    return np.array([x0 + moments["m10"] / moments["m00"], y0 + moments["m01"] / moments["m00"]]), ""


def tag_errors(image: np.ndarray, truth: dict) -> tuple[list[float], list[str]]:
    """OpenCV's tag corners against the true ones (module docs)."""
    gray = cv2.cvtColor(image.astype(np.uint8), cv2.COLOR_RGB2GRAY)
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    parameters.aprilTagQuadSigma = QUAD_SIGMA
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), parameters)
    corners, ids, _ = detector.detectMarkers(gray)
    found = {int(i): c.reshape(4, 2) - 0.5 for i, c in zip([] if ids is None else ids.flatten(), corners)}
    errors, missing = [], []
    height, width = gray.shape
    for tag in truth["tags"]:
        points = tag["corners_px"]
        if any(p is None or not (3 <= p[0] < width - 3 and 3 <= p[1] < height - 3) for p in points):
            continue  # not wholly in this view
        if tag["id"] not in found:
            missing.append(f"tag {tag['id']}")
            continue
        theirs = found[tag["id"]]
        for p in points:
            errors.append(float(np.min(np.linalg.norm(theirs - np.array(p), axis=1))))
    return errors, missing


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("servo")
    parser.add_argument("--max-median-px", type=float, default=0.1)
    parser.add_argument("--min-markers", type=int, default=40, help="fail when fewer markers are compared")
    parser.add_argument("--max-tag-median-px", type=float, default=0.1)
    parser.add_argument("--out", type=Path, help="keep the PNGs here (default: a temporary directory)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch)
        out.mkdir(parents=True, exist_ok=True)
        errors, left_out = [], []
        for scenario, at in VIEWS:
            image, truth = render(args.servo, scenario, at, out)
            for marker in truth["markers"]:
                height, width = image.shape[:2]
                centroid = marker["centroid_px"]
                if centroid is None or not (0 <= centroid[0] < width and 0 <= centroid[1] < height):
                    continue  # not in this view
                found, why = locate(image, marker)
                if found is None:
                    left_out.append(f"{scenario} at {at}, marker {marker['id']}: {why}")
                    continue
                errors.append(float(np.linalg.norm(found - np.array(marker["centroid_px"]))))
        tag_corner_errors, tags_missing, tag_view_medians = [], [], []
        for scenario, at in TAG_VIEWS:
            image, truth = render(args.servo, scenario, at, out)
            more, missing = tag_errors(image, truth)
            tag_corner_errors += more
            if more:
                tag_view_medians.append(f"{at} {np.median(more):.3f}")
            tags_missing += [f"{scenario} at {at}, {m}" for m in missing]
    if len(errors) < args.min_markers:
        print(f"{len(errors)} markers compared, fewer than {args.min_markers}: {left_out}", file=sys.stderr)
        return 1
    e = np.array(errors)
    median, p95, worst = np.median(e), np.percentile(e, 95), e.max()
    print(
        f"OpenCV {cv2.__version__} moments against the exact centroids: {len(e)} markers in {len(VIEWS)} views, "
        f"median {median:.4f} px, 95th percentile {p95:.4f} px, max {worst:.4f} px"
    )
    for line in left_out:
        print(f"  left out: {line}")
    if median > args.max_median_px:
        print(f"the median {median:.4f} px exceeds {args.max_median_px} px", file=sys.stderr)
        return 1
    t = np.array(tag_corner_errors)
    if len(t) < 16 or tags_missing:
        print(f"tags: {len(t)} corners compared, not found by OpenCV: {tags_missing}", file=sys.stderr)
        return 1
    tag_median = np.median(t)
    print(
        f"OpenCV ArUco (tag36h11, AprilTag refinement) against the exact tag corners: {len(t)} corners in "
        f"{len(TAG_VIEWS)} views, median {tag_median:.4f} px, 95th percentile {np.percentile(t, 95):.4f} px, "
        f"max {t.max():.4f} px (quad sigma {QUAD_SIGMA}; per view: {', '.join(tag_view_medians)})"
    )
    if tag_median > args.max_tag_median_px:
        print(f"the tags' median {tag_median:.4f} px exceeds {args.max_tag_median_px} px", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
