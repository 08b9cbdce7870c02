"""Finding a calibration board in an image: chessboard corners or asymmetric-circle centres.

Chessboards: `cv2.findChessboardCornersSB` (on a half-size copy first, which is fast, then at
full size), then `cv2.cornerSubPix` at full resolution with a window scaled to the squares: the
SB detector alone is off by 0.1-0.8 px on tilted, distorted views, the saddle refinement brings
that to ~0.03 px. Circle grids: `cv2.findCirclesGrid` with a blob detector for dark dots on a
light board and one for light dots on a dark board (IR: backlit or retro-reflective dots).
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.boards import Board

#: Detect on a half-size copy first when the image is at least this wide (px).
HALF_SIZE_FROM_PX = 900
#: Corners closer than this (px) cannot be measured reliably.
MIN_SPACING_PX = 6.0
#: A grid line may bend by at most this fraction of the spacing between neighbouring points.
MAX_BEND = 0.3


def detect_board(image: np.ndarray, board: Board) -> tuple[np.ndarray | None, str | None]:
    """(n, 2) float32 image points (px) in OpenCV's order, or (None, why)."""
    if board.kind == "chessboard":
        pts = _find_chessboard(image, board)
        if pts is None:
            return None, f"no {board.cols}x{board.rows} chessboard found"
    else:
        pts = _find_circles(image, board)
        if pts is None:
            return None, f"no {board.cols}x{board.rows} asymmetric circle grid found"
    why = check_grid(pts, board, image.shape)
    return (None, why) if why else (pts, None)


def _find_chessboard(image: np.ndarray, board: Board) -> np.ndarray | None:
    size = board.pattern_size
    found, corners = False, None
    if image.shape[1] >= HALF_SIZE_FROM_PX:
        small = cv2.resize(image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
        found, corners = cv2.findChessboardCornersSB(
            small, size, flags=cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if found:
            corners = corners.reshape(-1, 2) * 2.0 + 0.5  # pixel centres of the half-size copy
    if not found:
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(image, size, flags=flags)
        if not found:
            return None
        corners = corners.reshape(-1, 2)
    grid = corners.reshape(board.rows, board.cols, 2)
    spacing = min(
        np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
        np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
    )
    win = int(np.clip(spacing * 0.35, 2, 12))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    refined = cv2.cornerSubPix(
        image, corners.astype(np.float32).reshape(-1, 1, 2).copy(), (win, win), (-1, -1), criteria
    )
    return refined.reshape(-1, 2).astype(np.float32)


def _blob_detector(image: np.ndarray, color: int) -> cv2.SimpleBlobDetector:
    p = cv2.SimpleBlobDetector_Params()
    p.filterByColor, p.blobColor = True, color
    p.minArea = 9
    p.maxArea = image.shape[0] * image.shape[1] / 40.0
    p.filterByCircularity, p.minCircularity = True, 0.5
    p.filterByConvexity, p.minConvexity = True, 0.8
    p.filterByInertia, p.minInertiaRatio = True, 0.1
    p.minDistBetweenBlobs = 3
    return cv2.SimpleBlobDetector_create(p)


def _find_circles(image: np.ndarray, board: Board) -> np.ndarray | None:
    for color in (0, 255):  # dark dots on a light board, then light dots on a dark board
        det = _blob_detector(image, color)
        for flags in (
            cv2.CALIB_CB_ASYMMETRIC_GRID,
            cv2.CALIB_CB_ASYMMETRIC_GRID | cv2.CALIB_CB_CLUSTERING,
        ):
            found, centres = cv2.findCirclesGrid(
                image, board.pattern_size, flags=flags, blobDetector=det
            )
            if found:
                return centres.reshape(-1, 2).astype(np.float32)
    return None


def check_grid(pts: np.ndarray, board: Board, shape: tuple[int, ...]) -> str | None:
    """Why the detected points are not a plausible view of the board, or None."""
    h, w = shape[:2]
    if len(pts) != board.point_count or not np.all(np.isfinite(pts)):
        return f"bad corners: {len(pts)} points, expected {board.point_count}"
    if (
        np.any(pts[:, 0] < 0)
        or np.any(pts[:, 1] < 0)
        or np.any(pts[:, 0] > w - 1)
        or np.any(pts[:, 1] > h - 1)
    ):
        return "bad corners: points outside the image"
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    if d.min() < MIN_SPACING_PX:
        return f"bad corners: two points {d.min():.1f} px apart (board too far or too oblique)"
    if board.kind == "chessboard":
        g = pts.reshape(board.rows, board.cols, 2)
        for grid in (g, g.transpose(1, 0, 2)):
            step = np.linalg.norm(np.diff(grid, axis=1), axis=2)
            bend = np.linalg.norm(grid[:, 2:] - 2 * grid[:, 1:-1] + grid[:, :-2], axis=2)
            if np.any(bend > MAX_BEND * step[:, 1:]):
                return "bad corners: the corner grid is not a smooth lattice (mis-ordered or wrong corners)"
    return None
