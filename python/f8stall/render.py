"""A headless picture of the aircraft's attitude, drawn with numpy alone.

Top: the F-8 side on, pitched by theta against the horizon, its velocity vector at
the flight-path angle theta - alpha (so the angle between body and arrow is alpha)
and the elevator deflected on the tail (positive: trailing edge down, nose down).
Bottom: the recent alpha (blue) and elevator (red) traces, with the stall angle and
the elevator limit as grey lines.
"""

from __future__ import annotations

import math

import numpy as np

WIDTH, HEIGHT = 600, 400
SPLIT = 260  # rows of the attitude view; the traces get the rest

SKY = (200, 225, 250)
GROUND = (190, 170, 130)
PANEL = (250, 250, 250)
BODY = (60, 60, 70)
VELOCITY = (20, 150, 60)
ELEVATOR = (210, 40, 40)
ALPHA = (40, 80, 200)
GRID = (170, 170, 170)

_FUSELAGE = np.array(
    [(1.00, 0.00), (0.80, 0.06), (0.20, 0.08), (-0.75, 0.05), (-0.85, 0.22), (-0.95, 0.22),
     (-0.95, -0.03), (0.20, -0.07), (0.80, -0.05)]
)  # fmt: skip


def _line(img: np.ndarray, p0, p1, color, width: int = 2) -> None:
    (x0, y0), (x1, y1) = p0, p1
    n = int(math.hypot(x1 - x0, y1 - y0) * 2) + 2
    t = np.linspace(0.0, 1.0, n)
    xs = np.rint(x0 + (x1 - x0) * t).astype(np.int64)
    ys = np.rint(y0 + (y1 - y0) * t).astype(np.int64)
    r = width // 2
    for dx in range(-r, width - r):
        for dy in range(-r, width - r):
            x, y = xs + dx, ys + dy
            keep = (x >= 0) & (x < img.shape[1]) & (y >= 0) & (y < img.shape[0])
            img[y[keep], x[keep]] = color


def _polyline(img: np.ndarray, xs: np.ndarray, ys: np.ndarray, color, width: int = 2) -> None:
    for i in range(len(xs) - 1):
        _line(img, (xs[i], ys[i]), (xs[i + 1], ys[i + 1]), color, width)


def _fill_polygon(img: np.ndarray, pts: np.ndarray, color) -> None:
    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, img.shape[1] - 1), min(y1, img.shape[0] - 1)
    if x1 < x0 or y1 < y0:
        return
    gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
    inside = np.zeros(gx.shape, dtype=bool)
    xa, ya = pts[:, 0], pts[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    for i in range(len(pts)):
        crosses = (ya[i] > gy) != (yb[i] > gy)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = xa[i] + (gy - ya[i]) * (xb[i] - xa[i]) / (yb[i] - ya[i])
        inside ^= crosses & (gx < x_at)
    img[y0 : y1 + 1, x0 : x1 + 1][inside] = color


def _rotate(points: np.ndarray, angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return points @ np.array([[c, s], [-s, c]])


def draw_frame(
    alpha_rad: float,
    theta_rad: float,
    elevator_rad: float,
    alpha_trace_deg: np.ndarray,
    elevator_trace_deg: np.ndarray,
    elevator_limit_deg: float,
    stall_alpha_deg: float,
    trace_capacity: int,
) -> np.ndarray:
    """The frame as an ``(HEIGHT, WIDTH, 3)`` uint8 array."""
    img = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    img[:SPLIT] = SKY
    horizon = SPLIT * 3 // 4
    img[horizon:SPLIT] = GROUND
    img[SPLIT:] = PANEL

    # Attitude view: screen y grows downwards, so angles are negated.
    cx, cy, scale = WIDTH / 2, SPLIT * 0.45, 190.0
    centre = np.array([cx, cy])
    theta = theta_rad if math.isfinite(theta_rad) else 0.0
    alpha = alpha_rad if math.isfinite(alpha_rad) else 0.0
    body = _rotate(_FUSELAGE * [1.0, -1.0], -theta) * scale + centre
    _fill_polygon(img, body, BODY)
    tail = _rotate(np.array([[-0.92, 0.0]]), -theta)[0] * scale + centre
    elevator_dir = _rotate(np.array([[-0.28, 0.0]]), -(theta - elevator_rad))[0] * scale
    _line(img, tail, tail + elevator_dir, ELEVATOR, 5)
    gamma = theta - alpha
    arrow = np.array([math.cos(-gamma), math.sin(-gamma)]) * 150.0
    tip = centre + arrow
    _line(img, centre, tip, VELOCITY, 3)
    for side in (-1.0, 1.0):
        head = _rotate(np.array([[-0.12, 0.06 * side]]), -gamma)[0] * scale
        _line(img, tip, tip + head, VELOCITY, 3)

    # Traces: alpha on +-max(40 deg, stall + margin), elevator on +-its limit.
    top, bottom = SPLIT + 10, HEIGHT - 10
    mid, half = (top + bottom) / 2, (bottom - top) / 2
    alpha_span = max(40.0, stall_alpha_deg * 1.5)
    _line(img, (0, mid), (WIDTH - 1, mid), GRID, 1)
    for level in (stall_alpha_deg, -stall_alpha_deg):
        y = mid - level / alpha_span * half
        for x in range(0, WIDTH, 12):
            _line(img, (x, y), (x + 6, y), GRID, 1)
    for level in (half, -half):
        _line(img, (0, mid - level), (WIDTH - 1, mid - level), GRID, 1)
    n = len(alpha_trace_deg)
    if n >= 2:
        xs = np.linspace(0, (n - 1) / max(trace_capacity - 1, 1), n) * (WIDTH - 1)
        a = np.nan_to_num(np.clip(alpha_trace_deg, -alpha_span, alpha_span))
        e = np.nan_to_num(np.clip(elevator_trace_deg, -elevator_limit_deg, elevator_limit_deg))
        _polyline(img, xs, mid - e / elevator_limit_deg * half, ELEVATOR, 2)
        _polyline(img, xs, mid - a / alpha_span * half, ALPHA, 2)
    return img
