"""Wall directions: the line direction of every plan-mask pixel, and the building's direction families.
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy import signal


def orientations(mask: np.ndarray, sigma_px: float = 2.0, tile_px: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: (line direction in degrees [0, 180), coherence in [0, 1]) of the mask's structure.

    The structure tensor of the smoothed mask gives the gradient direction; the line runs across
    it. Coherence near 1 means one clear direction, near 0 a corner or a blob. Only the
    `tile_px`-square tiles holding mask pixels are filtered (each with a border as wide as the
    filters reach, so the values are those of the whole image): a site of scattered buildings
    costs its occupied area, not its extent. Elsewhere direction is 90 and coherence 0."""
    line_deg = np.full(mask.shape, 90.0, np.float32)
    coherence = np.zeros(mask.shape, np.float32)
    # reach of GaussianBlur(sigma) + Sobel + GaussianBlur(2 sigma): OpenCV's float kernels span 4 sigma
    pad = int(np.ceil(4 * sigma_px)) + 1 + int(np.ceil(8 * sigma_px)) + 1
    rows, cols = mask.shape
    occupied = _occupied_tiles(mask, tile_px)
    for tr, tc in zip(*np.nonzero(occupied)):
        r0, c0 = tr * tile_px, tc * tile_px
        r1, c1 = min(rows, r0 + tile_px), min(cols, c0 + tile_px)
        pr0, pc0, pr1, pc1 = max(0, r0 - pad), max(0, c0 - pad), min(rows, r1 + pad), min(cols, c1 + pad)
        deg, coh = _structure_tensor(mask[pr0:pr1, pc0:pc1], sigma_px)
        inner = (slice(r0 - pr0, r1 - pr0), slice(c0 - pc0, c1 - pc0))
        line_deg[r0:r1, c0:c1], coherence[r0:r1, c0:c1] = deg[inner], coh[inner]
    return line_deg, coherence


def _occupied_tiles(mask: np.ndarray, tile_px: int) -> np.ndarray:
    """(tile rows, tile cols) bool: the `tile_px`-square tiles of `mask` holding a True pixel."""
    occupied = np.zeros((-(-mask.shape[0] // tile_px), -(-mask.shape[1] // tile_px)), bool)
    rows, cols = np.nonzero(mask)
    occupied[rows // tile_px, cols // tile_px] = True
    return occupied


def _structure_tensor(mask: np.ndarray, sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(line direction deg, coherence) of one image (see `orientations`)."""
    img = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma_px)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), 2 * sigma_px)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), 2 * sigma_px)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), 2 * sigma_px)
    gradient_deg = 0.5 * np.degrees(np.arctan2(2 * jxy, jxx - jyy))
    line_deg = gradient_deg + np.float32(90.0)   # in [0, 180]: a compare folds 180 to 0, cheaper than %
    line_deg[line_deg >= 180.0] -= 180.0
    trace = jxx + jyy
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / np.maximum(trace, 1e-12)
    return line_deg, coherence


def direction_families(line_deg: np.ndarray, coherence: np.ndarray, mask: np.ndarray, cell_m: float,
                       dominant_deg: float, min_support_m: float = 1.0, tolerance_deg: float = 3.0,
                       min_coherence: float = 0.7) -> tuple[list[float], np.ndarray]:
    """Wall directions (degrees in [0, 180)) of one storey: the dominant pair (dominant_deg and
    dominant_deg + 90) refined on this storey's mask, then every other histogram peak (strongest
    first) farther than max(10 deg, 3 x `tolerance_deg`) from the families found so far whose clear
    pixels add up to `min_support_m` of face length. Returns (families, histogram of clear mask pixels per 0.5 deg)."""
    clear = mask & (coherence >= min_coherence)
    angles = line_deg[clear]
    hist = np.bincount(np.minimum((angles / 0.5).astype(np.int64), 359), minlength=360).astype(np.float64)
    families: list[float] = []
    for base in (dominant_deg % 180.0, (dominant_deg + 90.0) % 180.0):
        near = _angle_diff(angles, base) <= tolerance_deg
        if near.sum() * cell_m >= min_support_m:
            families.append(_circular_mean_deg(angles[near]))
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    min_px = min_support_m / cell_m
    peaks, props = signal.find_peaks(np.concatenate([smooth[-10:], smooth, smooth[:10]]), height=min_px / 4)
    # strongest first: a weak bump beside a real family must not take its place
    for p in (peaks - 10)[np.argsort(-props["peak_heights"], kind="stable")]:
        if not 0 <= p < 360:
            continue
        centre = (p + 0.5) * 0.5
        if any(_angle_diff(np.array([centre]), f)[0] <= max(10.0, 3 * tolerance_deg) for f in families):
            continue
        near = _angle_diff(angles, centre) <= tolerance_deg
        if near.sum() >= min_px:
            families.append(_circular_mean_deg(angles[near]))
    return families, hist


def _angle_diff(a: np.ndarray, b: float) -> np.ndarray:
    """Smallest difference of line directions (modulo 180 deg), in degrees."""
    return np.abs((a - b + 90.0) % 180.0 - 90.0)


def _circular_mean_deg(angles: np.ndarray) -> float:
    phase = np.exp(2j * np.radians(angles)).mean()
    return float(np.degrees(np.angle(phase)) / 2 % 180.0)


def family_labels(line_deg: np.ndarray, coherence: np.ndarray, mask: np.ndarray, families: list[float],
                  tolerance_deg: float = 8.0, min_coherence: float = 0.3) -> np.ndarray:
    """(rows, cols) int8: the family index of each mask pixel whose direction is within
    `tolerance_deg` of it, -1 elsewhere (corners, blobs, other directions)."""
    labels = np.full(mask.shape, -1, np.int8)
    usable = np.flatnonzero(mask & (coherence >= min_coherence))   # wall pixels only: a site is mostly empty
    angles = line_deg.reshape(-1)[usable]
    mine = np.full(len(usable), -1, np.int8)
    best = np.full(len(usable), np.inf, np.float32)
    for k, f in enumerate(families):
        d = _angle_diff(angles, f)
        take = (d <= tolerance_deg) & (d < best)
        mine[take], best[take] = k, d[take]
    labels.reshape(-1)[usable] = mine
    return labels


def refine_angle(x: np.ndarray, y: np.ndarray, weight: np.ndarray, angle_deg: float, search_deg: float = 1.0,
                 step_deg: float = 0.02, bin_m: float = 0.01) -> float:
    """The direction (deg) within `search_deg` of `angle_deg` that makes the across-line histogram
    of the weighted points (x, y, weight: plan cells of one family and their counts) sharpest
    (largest sum of squared bin counts): long faces then fall into one bin along their length.
    Cell centres are quantised, so several angles score alike: the middle of the best ones wins."""
    if len(x) < 2:
        return angle_deg
    angles = angle_deg + np.arange(-search_deg, search_deg + step_deg / 2, step_deg)
    scores = np.empty(len(angles))
    for i, a in enumerate(angles):
        c, s = np.cos(np.radians(a)), np.sin(np.radians(a))
        v = y * c - x * s
        h = np.bincount(((v - v.min()) / bin_m).astype(np.intp), weight)
        scores[i] = float(h @ h)
    best = angles[scores >= scores.max() * (1 - 1e-3)]
    return float(np.median(best)) % 180.0
