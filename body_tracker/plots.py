# SPDX-License-Identifier: BSD-3-Clause
"""Pictures of a tracked sequence against a reference: error plots, skeletons and GIFs.

Pictures of a tracked sequence against a reference: per-joint error over time, and
the estimated and reference skeletons drawn on every view (PNG frames and a GIF).

Drawn with OpenCV and numpy only (no plotting library is a dependency):

- :func:`error_plot`: one line per joint (mm against frame), coloured by body part,
  the per-frame mean (the HumanEva error) thick and black, with axes, ticks and a
  legend giving each joint's mean;
- :func:`draw_skeletons`: the joints' bones projected into one camera image, the
  estimate in orange and the reference in green;
- :func:`views`: every view of a frame side by side, cut around the person and
  shrunk to one size, for :func:`write_gif` (an animated GIF of all frames).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .body import JOINT_NAMES
from .camera import Camera

# bones of the 15-joint skeleton (formats.md §3), by joint name
BONES = (
    ("pelvis", "thorax"),
    ("thorax", "head"),
    ("pelvis", "right_hip"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("pelvis", "left_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("thorax", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("thorax", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
)
_J = {n: i for i, n in enumerate(JOINT_NAMES)}
ESTIMATE_COLOUR = (0, 140, 255)  # BGR orange
REFERENCE_COLOUR = (60, 200, 60)  # BGR green


def _joint_colour(name: str) -> tuple[int, int, int]:
    """Right side warm, left side cool, centre grey; darker further down the limb."""
    shade = {"hip": 1.0, "knee": 0.8, "ankle": 0.6, "shoulder": 1.0, "elbow": 0.8, "wrist": 0.6}
    part = name.split("_", 1)[-1]
    f = shade.get(part, 1.0)
    if name.startswith("right_"):
        base = (40, 60, 230) if part in ("hip", "knee", "ankle") else (40, 170, 240)
    elif name.startswith("left_"):
        base = (220, 90, 40) if part in ("hip", "knee", "ankle") else (200, 60, 170)
    else:
        base = {"pelvis": (120, 120, 120), "thorax": (90, 150, 90), "head": (60, 110, 160)}.get(
            name, (128,) * 3
        )
    return int(base[0] * f), int(base[1] * f), int(base[2] * f)


def _nice_step(span: float, ticks: int = 6) -> float:
    raw = max(span, 1e-9) / ticks
    mag = 10 ** np.floor(np.log10(raw))
    for m in (1, 2, 5, 10):
        if raw <= m * mag:
            return float(m * mag)
    return float(10 * mag)


def error_plot(
    frames,
    errors_mm: np.ndarray,
    names=JOINT_NAMES,
    title: str = "",
    size: tuple[int, int] = (1100, 560),
) -> np.ndarray:
    """A BGR image: ``errors_mm`` (F, J) per joint against ``frames`` (F,), NaN = unknown."""
    frames = np.asarray(frames, float)
    err = np.asarray(errors_mm, float)
    w, h = size
    left, right, top, bottom = 64, 210, 34, 44
    img = np.full((h, w, 3), 255, np.uint8)
    x0, x1, y0, y1 = left, w - right, top, h - bottom
    finite = err[np.isfinite(err)]
    ymax = float(np.percentile(finite, 99.5)) * 1.05 if finite.size else 1.0
    ymax = max(ymax, 10.0)
    fmin, fmax = (float(frames.min()), float(frames.max())) if frames.size else (0.0, 1.0)
    if fmax <= fmin:
        fmax = fmin + 1.0

    def px(f, e):
        return (
            x0 + (f - fmin) / (fmax - fmin) * (x1 - x0),
            y1 - np.clip(e, 0, ymax) / ymax * (y1 - y0),
        )

    font = cv2.FONT_HERSHEY_SIMPLEX
    ystep = _nice_step(ymax)
    for v in np.arange(0.0, ymax + 1e-9, ystep):
        _, y = px(fmin, v)
        cv2.line(img, (x0, int(y)), (x1, int(y)), (225, 225, 225), 1)
        cv2.putText(img, f"{v:g}", (6, int(y) + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    xstep = _nice_step(fmax - fmin)
    for v in np.arange(np.ceil(fmin / xstep) * xstep, fmax + 1e-9, xstep):
        x, _ = px(v, 0.0)
        cv2.line(img, (int(x), y1), (int(x), y1 + 4), (0, 0, 0), 1)
        cv2.putText(img, f"{v:g}", (int(x) - 10, y1 + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    cv2.putText(img, "frame", ((x0 + x1) // 2 - 20, h - 8), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "error (mm)", (6, 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    if title:
        cv2.putText(img, title, (x0 + 90, 20), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)

    def polyline(values, colour, thickness):
        ok = np.isfinite(values)
        # one polyline per run of known values
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        for r in runs:
            x, y = px(frames[r], values[r])
            pts = np.round(np.stack([x, y], 1) * 16).astype(np.int32)
            cv2.polylines(img, [pts], False, colour, thickness, cv2.LINE_AA, shift=4)

    legend_y = y0 + 4
    for k, name in enumerate(names):
        col = err[:, k] if err.ndim == 2 and k < err.shape[1] else np.full(len(frames), np.nan)
        if not np.isfinite(col).any():
            continue
        colour = _joint_colour(name)
        polyline(col, colour, 1)
        legend_y += 16
        cv2.line(img, (x1 + 12, legend_y - 4), (x1 + 30, legend_y - 4), colour, 2)
        cv2.putText(
            img,
            f"{name} {np.nanmean(col):.0f}",
            (x1 + 36, legend_y),
            font,
            0.4,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    known = np.isfinite(err).sum(axis=1) if err.ndim == 2 else np.zeros(len(frames), int)
    mean = (
        np.where(
            known > 0,
            np.nansum(np.where(np.isfinite(err), err, 0.0), axis=1) / np.maximum(known, 1),
            np.nan,
        )
        if err.ndim == 2
        else np.full(len(frames), np.nan)
    )
    polyline(mean, (0, 0, 0), 3)
    legend_y += 20
    cv2.line(img, (x1 + 12, legend_y - 4), (x1 + 30, legend_y - 4), (0, 0, 0), 3)
    text = f"mean {np.mean(mean[np.isfinite(mean)]):.1f}" if np.isfinite(mean).any() else "mean -"
    cv2.putText(img, text, (x1 + 36, legend_y), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def joint_errors(result, truth) -> tuple[np.ndarray, np.ndarray]:
    """Return the per-joint errors of a result track against a reference, frame by frame.

    (frames (F,), errors (F, 15) mm) of a result :class:`joints.JointTrack` against a
    reference one, over the frames both hold (NaN where a joint is unknown in either).
    """
    index = {int(f): i for i, f in enumerate(truth.frames)}
    frames, rows = [], []
    for i, f in enumerate(result.frames):
        j = index.get(int(f))
        if j is None:
            continue
        frames.append(int(f))
        rows.append(np.linalg.norm(result.positions[i] - truth.positions[j], axis=1) * 1000.0)
    return np.array(frames, int), (np.array(rows) if rows else np.zeros((0, len(JOINT_NAMES))))


def draw_skeletons(
    image: np.ndarray,
    camera: Camera,
    estimate: np.ndarray | None,
    reference: np.ndarray | None = None,
    label: str = "",
) -> np.ndarray:
    """``image`` with the bones of ``estimate`` and ``reference`` (15, 3) drawn."""
    out = np.ascontiguousarray(image.copy())
    thick = max(1, int(round(out.shape[0] / 400)))
    for joints, colour in ((reference, REFERENCE_COLOUR), (estimate, ESTIMATE_COLOUR)):
        if joints is None:
            continue
        joints = np.asarray(joints, float)
        px = np.full((len(joints), 2), np.nan)
        ok = np.all(np.isfinite(joints), axis=1)
        if ok.any():
            in_front = camera.depth(joints[ok]) > 0
            p = camera.project(joints[ok])
            p[~in_front] = np.nan
            px[ok] = p
        for a, b in BONES:
            pa, pb = px[_J[a]], px[_J[b]]
            if np.all(np.isfinite(pa)) and np.all(np.isfinite(pb)):
                cv2.line(
                    out,
                    tuple(int(v) for v in np.round(pa)),
                    tuple(int(v) for v in np.round(pb)),
                    colour,
                    thick + 1,
                    cv2.LINE_AA,
                )
        for p in px:
            if np.all(np.isfinite(p)):
                cv2.circle(
                    out, (int(round(p[0])), int(round(p[1]))), thick + 2, colour, -1, cv2.LINE_AA
                )
    if label:
        cv2.putText(out, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(
            out, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA
        )
    return out


def _crop_box(cam: Camera, joints_sets, aspect: float, shape) -> tuple[int, int, int, int] | None:
    """Return a box around the projected joints in one camera, or None when none is in front.

    (x0, y0, x1, y1): a box of width/height ``aspect`` around the projected joints,
    with room around them, inside the image; None when no joint is in front.
    """
    pts = []
    for j in joints_sets:
        if j is None:
            continue
        j = np.asarray(j, float)
        j = j[np.all(np.isfinite(j), axis=1)]
        if len(j):
            j = j[cam.depth(j) > 0]
            pts.append(cam.project(j)) if len(j) else None
    if not pts:
        return None
    p = np.concatenate(pts)
    h_img, w_img = shape[:2]
    (x0, y0), (x1, y1) = p.min(axis=0), p.max(axis=0)
    h = min(max(1.4 * (y1 - y0), 1.4 * (x1 - x0) / aspect, 0.3 * h_img), h_img)
    w = min(aspect * h, w_img)
    h = w / aspect
    cx = np.clip(0.5 * (x0 + x1), w / 2, w_img - w / 2)
    cy = np.clip(0.5 * (y0 + y1), h / 2, h_img - h / 2)
    return (
        int(round(cx - w / 2)),
        int(round(cy - h / 2)),
        int(round(cx + w / 2)),
        int(round(cy + h / 2)),
    )


def views(
    images,
    cameras,
    estimate,
    reference=None,
    frame: int | None = None,
    height: int = 480,
    crop: float | None = 0.6,
) -> np.ndarray:
    """Draw every camera's view of one frame side by side, with the skeletons.

    Every camera's view of one frame side by side, each ``height`` rows; with ``crop``
    (a width/height ratio) cut around the person first, so every tile has one size.
    """
    tiles = []
    for img, cam in zip(images, cameras):
        label = cam.name + (f" frame {frame}" if frame is not None else "")
        tile = draw_skeletons(img, cam, estimate, reference)
        box = _crop_box(cam, (estimate, reference), crop, tile.shape) if crop else None
        if box is not None:
            x0, y0, x1, y1 = box
            tile = tile[max(y0, 0) : y1, max(x0, 0) : x1]
        if box is not None and crop is not None:
            width = int(round(crop * height))
        else:
            width = int(round(tile.shape[1] * height / tile.shape[0]))
        if height and tile.shape[:2] != (height, width):
            tile = cv2.resize(tile, (max(1, width), height), interpolation=cv2.INTER_AREA)
        tile = np.ascontiguousarray(tile)
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(
            tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(tile)
    return np.hstack(tiles)


def write_gif(path, pictures: list, fps: float = 10.0) -> None:
    """An animated GIF of ``pictures`` (BGR, same size) at ``fps``."""
    if not pictures:
        raise ValueError("no pictures for the GIF")
    if hasattr(cv2, "Animation"):  # OpenCV >= 4.11: frame durations in milliseconds
        anim = cv2.Animation()
        anim.frames = list(pictures)
        anim.durations = [int(round(1000.0 / max(fps, 0.1)))] * len(pictures)
        ok = cv2.imwriteanimation(str(path), anim)
    else:
        ok = cv2.imwritemulti(str(path), list(pictures))
    if not ok:
        raise OSError(f"{path}: cannot write the GIF")


def write_error_plot(path, result, truth, title: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Write :func:`error_plot` of ``result`` against ``truth`` (JointTracks) as a PNG."""
    frames, err = joint_errors(result, truth)
    if not cv2.imwrite(str(Path(path)), error_plot(frames, err, title=title)):
        raise OSError(f"{path}: cannot write the plot")
    return frames, err
