# SPDX-License-Identifier: BSD-3-Clause
"""The static scene: a room of oriented boxes with procedural materials.

A room (tiled or planked floor, four walls with baseboards, ceiling) with posters, a
whiteboard, a door, windows, bookshelves and wall shelves, a countertop with long
straight high-contrast edges (the thesis's Figure 2.12) placed beyond the path as
seen from the side camera, and floor clutter placed beyond the walk as some camera
sees it.  An object is re-drawn if it would stand within 0.6 m of the walk (0.4 m for
furniture against a wall), within 1.2 m of a camera, on another object, or across
any camera's line of sight to the person's surface (sampled, with 3 cm to spare) or
to the countertop's top.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from .gait import _Path
from .person import _Light, _Person, _surface_chunks
from .stress import Stress
from .texture import _hsv, _periodic_noise, _sample

Material = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""Albedo (N, 3) of points on a box: face (N,) = 2 * axis + (1 if the + side), and the
face's own coordinates a, b in metres from the box's low corner along its other two
axes (in axis order, so b is the height on vertical faces)."""


@dataclass
class _Box:
    """An oriented box (yaw about z only).  ``inside`` boxes (the room) are seen from within."""

    centre: np.ndarray
    yaw: float
    half: np.ndarray
    material: Material
    inside: bool = False

    @property
    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def corners(self) -> np.ndarray:
        """(8, 3) world corners, index 4 ix + 2 iy + iz (0 = low side, 1 = high side)."""
        signs = np.array(
            [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float
        )
        return self.centre + (signs * self.half) @ self.rotation.T

    def footprint_distance(self, xy: np.ndarray) -> np.ndarray:
        """Horizontal distance from points (N, 2) to the box's footprint (0 inside)."""
        local = (xy - self.centre[:2]) @ self.rotation[:2, :2]
        return np.linalg.norm(np.maximum(np.abs(local) - self.half[:2], 0.0), axis=1)

    def segment_hits(
        self, origins: np.ndarray, ends: np.ndarray, grow: float = 0.03
    ) -> np.ndarray:
        """Whether segments origin -> end (N, 3) pass through the box grown by ``grow``."""
        o = (origins - self.centre) @ self.rotation
        d = (ends - origins) @ self.rotation
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)
        h = self.half + grow
        t1, t2 = (-h - o) / d, (h - o) / d
        near = np.minimum(t1, t2).max(axis=1)
        far = np.maximum(t1, t2).min(axis=1)
        return (near <= far) & (far >= 0.0) & (near <= 1.0)


@dataclass
class _Scene:
    room: _Box
    boxes: list
    countertop: _Box
    occluder: _Box | None = None  # seen in the frames of occluder_camera only (the stress option)
    occluder_camera: str | None = None


class _Noise:
    """Tileable noise textures sampled in metres."""

    def __init__(self, rng):
        self.fine = _periodic_noise(rng, 256, 256, 1.0)
        self.coarse = _periodic_noise(rng, 128, 128, 6.0)

    def __call__(self, a, b, metres: float, coarse: bool = False):
        tex = self.coarse if coarse else self.fine
        n = tex.shape[0]
        return _sample(tex, a / metres * n, b / metres * n)


def _paint(colour, noise: _Noise, amount: float = 0.03) -> Material:
    colour = np.asarray(colour, dtype=np.float32)

    def material(face, a, b):
        return (
            colour
            * (1 + amount * noise(a, b, 0.8) + amount * noise(a, b, 4.0, coarse=True))[:, None]
        )

    return material


def _picture(image: np.ndarray, front: int, size: tuple, frame) -> Material:
    """``image`` on face ``front`` (spanning ``size`` = its (a, b) extent), ``frame`` elsewhere."""
    frame_colour = np.asarray(frame, dtype=np.float32)
    h, w = image.shape[:2]

    def material(face, a, b):
        out = np.broadcast_to(frame_colour, (a.size, 3)).copy()
        on = face == front
        out[on] = _sample(
            image, a[on] / size[0] * w - 0.5, (1 - b[on] / size[1]) * h - 0.5, wrap=False
        )
        return out

    return material


def _cabinet(body, top, noise: _Noise, doors: float, top_face: int = 5) -> Material:
    """Cabinet fronts: door gaps every ``doors`` metres, a drawer line, a dark kick plate."""
    body = np.asarray(body, dtype=np.float32)
    top = np.asarray(top, dtype=np.float32)

    def material(face, a, b):
        out = body * (1 + 0.02 * noise(a, b, 0.8))[:, None]
        gap = (np.abs((a / doors + 0.5) % 1.0 - 0.5) * doors < 0.004) | (np.abs(b - 0.72) < 0.003)
        out = np.where(gap[:, None], body * 0.45, out)
        out = np.where((b < 0.1)[:, None], np.float32(0.12), out)
        speck = np.clip(noise(a, b, 0.3) - 1.6, 0, 1)[:, None]
        granite = top * (1 + 0.25 * noise(a, b, 0.5))[:, None] + 0.5 * speck
        return np.where((face == top_face)[:, None], granite, out)

    return material


def _crate(colour, noise: _Noise, size: np.ndarray) -> Material:
    """A cardboard box: darker along the edges, a tape strip across the top."""
    colour = np.asarray(colour, dtype=np.float32)
    ext = 2 * size

    def material(face, a, b):
        axis = face // 2
        others = np.array([[1, 2], [0, 2], [0, 1]])[axis]
        ea, eb = ext[others[:, 0]], ext[others[:, 1]]
        edge = np.minimum(np.minimum(a, ea - a), np.minimum(b, eb - b))
        out = (
            colour
            * (1 + 0.05 * noise(a, b, 0.6))[:, None]
            * np.where(edge < 0.015, 0.8, 1.0)[:, None]
        )
        tape = (face == 5) & (np.abs(b - eb / 2) < 0.025)
        return np.where(tape[:, None], colour * 1.25, out)

    return material


def _poster(rng, w_m: float, h_m: float) -> np.ndarray:
    """A random poster: coloured background, shapes, a title bar and lines of 'text'."""
    w, h = max(int(w_m * 300), 8), max(int(h_m * 300), 8)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = rng.uniform(0.1, 0.95, 3)
    for _ in range(rng.integers(2, 7)):
        c = tuple(float(v) for v in rng.uniform(0, 1, 3))
        if rng.uniform() < 0.5:
            p0 = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            p1 = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            cv2.rectangle(img, p0, p1, c, -1)
        else:
            centre = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            cv2.circle(img, centre, int(rng.uniform(0.05, 0.3) * w), c, -1)
    ink = tuple(
        float(v)
        for v in (rng.uniform(0, 0.2, 3) if rng.uniform() < 0.6 else rng.uniform(0.8, 1, 3))
    )
    cv2.rectangle(img, (int(0.08 * w), int(0.06 * h)), (int(0.92 * w), int(0.16 * h)), ink, -1)
    y = 0.7 * h
    while y < 0.94 * h:
        x = 0.08 * w
        while x < 0.9 * w:
            word = rng.uniform(0.03, 0.12) * w
            cv2.rectangle(
                img,
                (int(x), int(y)),
                (int(min(x + word, 0.92 * w)), int(y + 0.012 * h + 2)),
                ink,
                -1,
            )
            x += word + 0.02 * w
        y += 0.045 * h
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (0.95, 0.95, 0.95), max(2, w // 60))
    return img


def _bookcase(rng, w_m: float, h_m: float, wood) -> np.ndarray:
    """The front of a bookcase: frame, shelves and rows of books of random colours."""
    px = 250
    w, h = int(w_m * px), int(h_m * px)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = np.asarray(wood) * 0.35
    board = int(0.025 * px)
    shelves = np.linspace(0, h - 1, int(h_m / rng.uniform(0.3, 0.4)) + 2).astype(int)
    for top, bottom in zip(shelves[:-1], shelves[1:]):
        x = board
        while x < w - board:
            bw = int(rng.uniform(0.02, 0.05) * px)
            bh = int((bottom - top - board) * rng.uniform(0.6, 0.95))
            if rng.uniform() < 0.12:
                x += bw * 2
                continue
            c = tuple(float(v) for v in rng.uniform(0.05, 0.85, 3))
            cv2.rectangle(img, (x, bottom - bh), (min(x + bw, w - board), bottom), c, -1)
            x += bw + 1
        cv2.rectangle(
            img,
            (0, bottom - board // 2),
            (w - 1, bottom + board // 2),
            tuple(float(v) for v in wood),
            -1,
        )
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), tuple(float(v) for v in wood), board)
    return img


def _whiteboard(rng, w_m: float, h_m: float) -> np.ndarray:
    w, h = int(w_m * 250), int(h_m * 250)
    img = np.full((h, w, 3), 0.93, dtype=np.float32)
    for _ in range(rng.integers(4, 12)):
        steps = rng.normal(0, 0.05 * w, (rng.integers(3, 8), 2))
        pts = np.cumsum(steps, axis=0) + rng.uniform(0.1, 0.9, 2) * (w, h)
        c = ((0.1, 0.1, 0.5), (0.05, 0.05, 0.05), (0.6, 0.1, 0.1), (0.1, 0.45, 0.15))[
            rng.integers(4)
        ]
        cv2.polylines(img, [pts.astype(np.int32)], False, c, 2)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (0.55, 0.55, 0.57), max(3, w // 80))
    return img


def _door(w_m: float, h_m: float, colour) -> np.ndarray:
    w, h = int(w_m * 200), int(h_m * 200)
    c = tuple(float(v) for v in colour)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = colour
    dark = tuple(float(v) * 0.7 for v in colour)
    for y0, y1 in ((0.08, 0.45), (0.55, 0.92)):
        cv2.rectangle(img, (int(0.15 * w), int(y0 * h)), (int(0.85 * w), int(y1 * h)), dark, 3)
    cv2.rectangle(
        img, (int(0.78 * w), int(0.5 * h)), (int(0.9 * w), int(0.52 * h)), (0.75, 0.75, 0.72), -1
    )
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), tuple(v * 0.6 for v in c), max(4, w // 25))
    return img


def _window(rng, w_m: float, h_m: float) -> np.ndarray:
    w, h = int(w_m * 200), int(h_m * 200)
    sky = np.linspace(0.95, 0.75, h)[:, None, None] * np.array([0.85, 0.92, 1.0])
    img = np.broadcast_to(sky, (h, w, 3)).astype(np.float32).copy()
    frame = tuple(
        float(v) for v in ((0.92, 0.92, 0.9) if rng.uniform() < 0.5 else (0.25, 0.25, 0.27))
    )
    for k in range(1, int(rng.integers(2, 4))):
        cv2.line(img, (int(k * w / 3), 0), (int(k * w / 3), h), frame, max(3, w // 60))
    cv2.line(img, (0, h // 2), (w, h // 2), frame, max(3, w // 60))
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), frame, max(6, w // 30))
    return img


def _room_material(rng, noise: _Noise) -> Material:
    """Floor tiles or planks, four painted walls, a ceiling with lights.

    The walls have a baseboard, sometimes a dado.
    """
    walls = [
        np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.6, 0.9)), 0, 1)
        for _ in range(4)
    ]
    dado = [
        (
            rng.uniform(0.7, 1.1),
            np.clip(_hsv(rng.uniform(), rng.uniform(0.1, 0.4), rng.uniform(0.3, 0.7)), 0, 1),
        )
        if rng.uniform() < 0.4
        else None
        for _ in range(4)
    ]
    trim = np.array([0.15, 0.14, 0.13]) if rng.uniform() < 0.5 else np.array([0.9, 0.9, 0.88])
    planks = rng.uniform() < 0.5
    floor = (
        np.clip(_hsv(rng.uniform(0.05, 0.12), rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.6)), 0, 1)
        if planks
        else np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.45, 0.85)), 0, 1)
    )
    table = rng.normal(0, 1, (64, 64)).astype(np.float32)
    tile = rng.uniform(0.3, 0.6)
    grout = np.clip(floor * rng.uniform(0.4, 1.4), 0, 1)
    plank_w, plank_l = rng.uniform(0.12, 0.22), rng.uniform(0.8, 1.6)
    ceiling = np.array([0.9, 0.9, 0.88])
    panel = rng.uniform(1.5, 2.5)

    def material(face, a, b):
        out = np.empty((a.size, 3), dtype=np.float32)
        for f in range(4):
            on = face == f
            if not on.any():
                continue
            aa, bb = a[on], b[on]
            col = (
                walls[f]
                * (1 + 0.025 * noise(aa, bb, 0.8) + 0.03 * noise(aa, bb, 6.0, coarse=True))[
                    :, None
                ]
            )
            dado_f = dado[f]
            if dado_f is not None:
                height, colour = dado_f
                col = np.where((bb < height)[:, None], colour, col)
                col = np.where((np.abs(bb - height) < 0.02)[:, None], trim, col)
            out[on] = np.where((bb < 0.1)[:, None], trim, col)
        on = face == 4
        aa, bb = a[on], b[on]
        if planks:
            row = np.floor(bb / plank_w).astype(np.int64)
            shift = table[row % 64, 7] * plank_l
            col_i = np.floor((aa + shift) / plank_l).astype(np.int64)
            base = floor * (1 + 0.1 * table[row % 64, col_i % 64])[:, None]
            grain = noise(aa, bb * 20, 1.0)
            col = base * (1 + 0.06 * grain)[:, None]
            seam = (np.abs(bb / plank_w - np.round(bb / plank_w)) * plank_w < 0.002) | (
                np.abs((aa + shift) / plank_l - np.round((aa + shift) / plank_l)) * plank_l < 0.003
            )
        else:
            ix, iy = np.floor(aa / tile).astype(np.int64), np.floor(bb / tile).astype(np.int64)
            col = floor * (1 + 0.06 * table[ix % 64, iy % 64] + 0.03 * noise(aa, bb, 0.8))[:, None]
            seam = (np.abs(aa / tile - np.round(aa / tile)) * tile < 0.004) | (
                np.abs(bb / tile - np.round(bb / tile)) * tile < 0.004
            )
        out[on] = np.where(seam[:, None], grout if not planks else floor * 0.5, col)
        on = face == 5
        aa, bb = a[on], b[on]
        lamp = (np.abs((aa / panel) % 1.0 - 0.5) < 0.15) & (np.abs((bb / panel) % 1.0 - 0.5) < 0.3)
        # the ceiling faces away from the key light: its lamps and their bounce light it
        plaster = 1.6 * ceiling * (1 + 0.02 * noise(aa, bb, 0.8))[:, None]
        out[on] = np.where(lamp[:, None], np.float32(3.0), plaster)
        return out

    return material


def _person_targets(person: _Person, states, feet) -> np.ndarray:
    """Points on the person's surface for occlusion tests.

    Every 2nd frame, a subset of vertices.
    """
    pts = []
    for k, surf in _surface_chunks(person, states[::2], (feet[0][::2], feet[1][::2])):
        pts.append(surf.verts[:, ::17].reshape(-1, 3))
    return np.concatenate(pts)


class _Placer:
    """Accepts boxes that keep off the walk, the cameras and each other, and hide nothing.

    Clearances: 0.6 m from the walk, 1.2 m from the cameras.
    """

    def __init__(self, cams, room: _Box, corridor: np.ndarray, targets: np.ndarray):
        self.cams = cams
        self.room = room
        self.corridor = corridor
        self.targets = targets
        self.floor_boxes: list[_Box] = []

    def hides(self, box: _Box) -> bool:
        for cam in self.cams:
            origins = np.broadcast_to(cam.center, self.targets.shape)
            if box.segment_hits(origins, self.targets).any():
                return True
        return False

    def inside_room(self, box: _Box) -> bool:
        local = (box.corners()[:, :2] - self.room.centre[:2]) @ self.room.rotation[:2, :2]
        return bool(np.all(np.abs(local) <= self.room.half[:2] + 1e-6))

    def overlaps(self, box: _Box) -> bool:
        for other in self.floor_boxes:
            # separating axis test of the two footprints, 5 cm apart at least
            for axis_box in (box, other):
                for axis in axis_box.rotation[:2, :2].T:
                    pa = box.corners()[::2, :2] @ axis
                    pb = other.corners()[::2, :2] @ axis
                    if pa.max() + 0.05 < pb.min() or pb.max() + 0.05 < pa.min():
                        break
                else:
                    continue
                break
            else:
                return True
        return False

    def accept(self, box: _Box, clearance: float = 0.6) -> bool:
        cams_xy = np.array([c.center[:2] for c in self.cams])
        if (
            not self.inside_room(box)
            or box.footprint_distance(self.corridor).min() < clearance
            or box.footprint_distance(cams_xy).min() < 1.2
            or self.overlaps(box)
            or self.hides(box)
        ):
            return False
        self.floor_boxes.append(box)
        return True


def _draw_scene(rng, cams, person: _Person, states, feet, path: _Path) -> _Scene:
    """Room, wall decorations, countertop and floor clutter (see the module docstring)."""
    noise = _Noise(rng)
    pelvis = states[:, :2]
    corridor = np.concatenate([pelvis, feet[0][:, 0, :2], feet[0][:, 1, :2]])
    centre = pelvis.mean(axis=0)
    yaw = path.mid_heading + rng.uniform(-0.25, 0.25)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    # each wall 2.8-4.2 m beyond the walk, or just behind the cameras on its side
    cam_local = np.array([(c.center[:2] - centre) @ rot for c in cams])
    walk_local = (corridor - centre) @ rot
    hi = np.maximum(
        np.maximum(cam_local.max(axis=0), 0.0) + rng.uniform(0.8, 1.6, 2),
        walk_local.max(axis=0) + rng.uniform(2.8, 4.2, 2),
    )
    lo = np.minimum(
        np.minimum(cam_local.min(axis=0), 0.0) - rng.uniform(0.8, 1.6, 2),
        walk_local.min(axis=0) - rng.uniform(2.8, 4.2, 2),
    )
    half = np.array([*((hi - lo) / 2), rng.uniform(1.4, 1.7)])
    mid = centre + rot @ ((hi + lo) / 2)
    room = _Box(
        np.array([mid[0], mid[1], half[2]]), yaw, half, _room_material(rng, noise), inside=True
    )
    targets = _person_targets(person, states, feet)
    placer = _Placer(cams, room, corridor, targets)
    countertop = _place_countertop(rng, placer, noise, cams[0], corridor, path)
    top = countertop.corners()[1::2]
    grid = np.linspace(0.1, 0.9, 5)
    placer.targets = np.concatenate(
        [
            targets,
            (
                top[0]
                + grid[:, None, None] * (top[2] - top[0])
                + grid[None, :, None] * (top[1] - top[0])
            ).reshape(-1, 3),
        ]
    )
    boxes = [countertop]
    boxes += _wall_items(rng, placer, noise, room)
    boxes += _floor_clutter(rng, placer, noise, cams, corridor)
    return _Scene(room=room, boxes=boxes, countertop=countertop)


def _place_countertop(
    rng, placer: _Placer, noise: _Noise, side_cam, corridor, path: _Path
) -> _Box:
    """A long countertop beyond the walk as the side camera sees it, parallel to the walk."""
    body = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.78, 0.92)), 0, 1)
    top = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.3), rng.uniform(0.06, 0.14)), 0, 1)
    centre = corridor.mean(axis=0)
    away = centre - side_cam.center[:2]
    away /= np.linalg.norm(away)
    edge = np.max((corridor - centre) @ away)
    for attempt in range(400):
        reach = edge + rng.uniform(0.9, 1.9) + attempt * 0.005
        along = rng.uniform(-1.0, 1.0)
        pos = (
            centre
            + reach * away
            + along * np.array([np.cos(path.mid_heading), np.sin(path.mid_heading)])
        )
        half = np.array([rng.uniform(1.2, 1.9), 0.3, rng.uniform(0.43, 0.47)])
        box = _Box(
            np.array([pos[0], pos[1], half[2]]),
            path.mid_heading + rng.uniform(-0.1, 0.1),
            half,
            _cabinet(body, top, noise, rng.uniform(0.45, 0.6)),
        )
        if placer.accept(box):
            return box
    raise RuntimeError("no place for the countertop")


def _wall_items(rng, placer: _Placer, noise: _Noise, room: _Box) -> list:
    """Posters, whiteboards, doors, windows, bookcases and shelves along the four walls."""
    out = []
    wood = np.clip(
        _hsv(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6)), 0, 1
    )
    for wall in range(4):
        axis, sign = wall // 2, 1.0 if wall % 2 else -1.0
        along_axis = 1 - axis
        length = room.half[along_axis]
        cursor = -length + rng.uniform(0.2, 1.0)
        while True:
            kind = ("poster", "poster", "whiteboard", "door", "window", "bookcase", "shelf")[
                rng.integers(7)
            ]
            width = {
                "poster": rng.uniform(0.5, 1.1),
                "whiteboard": rng.uniform(1.5, 2.4),
                "door": 0.9,
                "window": rng.uniform(1.2, 2.0),
                "bookcase": rng.uniform(0.8, 1.6),
                "shelf": rng.uniform(1.5, 3.0),
            }[kind]
            if cursor + width > length - 0.2:
                break
            mid = cursor + width / 2
            cursor += width + rng.uniform(0.3, 1.5)
            placed = []
            for depth, z0, height, span, shift, material in _wall_item(
                rng, kind, width, wood, noise
            ):
                local = np.zeros(3)
                local[axis] = sign * (room.half[axis] - depth / 2)
                local[along_axis] = mid + shift
                half = np.zeros(3)
                half[axis], half[along_axis], half[2] = depth / 2, span / 2, height / 2
                centre = np.array(
                    [*(room.centre[:2] + room.rotation[:2, :2] @ local[:2]), z0 + height / 2]
                )
                placed.append(_Box(centre, room.yaw, half, material(axis, -sign, half)))
            if kind in ("bookcase", "shelf"):
                if not placer.accept(placed[0], clearance=0.4):
                    continue
                if any(placer.hides(b) for b in placed[1:]):
                    placer.floor_boxes.pop()
                    continue
            elif any(placer.hides(b) for b in placed):
                continue
            out += placed
    return out


def _wall_item(rng, kind: str, width: float, wood, noise: _Noise):
    """The boxes of one wall item.

    Each is (depth, bottom, height, width, shift along the wall, material factory).

    A material factory takes (wall axis, inward sign, half extents) and returns the
    box's material, so pictures land on the face looking into the room.
    """

    def picture(image, frame):
        def make(axis, inward, half):
            front = 2 * axis + (1 if inward > 0 else 0)
            return _picture(image, front, (2 * half[1 - axis], 2 * half[2]), frame)

        return make

    def flat(colour):
        return lambda axis, inward, half: _paint(colour, noise)

    if kind == "poster":
        height = width * rng.uniform(1.2, 1.5)
        return [
            (
                0.01,
                rng.uniform(1.5, 1.8) - height / 2,
                height,
                width,
                0.0,
                picture(_poster(rng, width, height), (0.9, 0.9, 0.9)),
            )
        ]
    if kind == "whiteboard":
        height = rng.uniform(1.0, 1.2)
        return [
            (
                0.03,
                0.9,
                height,
                width,
                0.0,
                picture(_whiteboard(rng, width, height), (0.55, 0.55, 0.57)),
            )
        ]
    if kind == "door":
        colour = np.clip(_hsv(rng.uniform(), rng.uniform(0.1, 0.5), rng.uniform(0.3, 0.8)), 0, 1)
        return [(0.04, 0.0, 2.05, width, 0.0, picture(_door(width, 2.05, colour), colour * 0.6))]
    if kind == "window":
        height = rng.uniform(1.0, 1.3)
        return [
            (
                0.02,
                rng.uniform(0.9, 1.1),
                height,
                width,
                0.0,
                picture(_window(rng, width, height), (0.9, 0.9, 0.88)),
            )
        ]
    if kind == "bookcase":
        height = rng.uniform(1.6, 2.1)
        return [
            (0.35, 0.0, height, width, 0.0, picture(_bookcase(rng, width, height, wood), wood))
        ]
    z = rng.uniform(1.6, 2.0)
    items = [(0.25, z, 0.03, width, 0.0, flat(wood))]
    x = -width / 2 + rng.uniform(0.05, 0.3)
    while True:
        span = rng.uniform(0.1, 0.4)
        if x + span > width / 2 - 0.05:
            return items
        items.append(
            (
                rng.uniform(0.1, 0.22),
                z + 0.03,
                rng.uniform(0.08, 0.3),
                span,
                x + span / 2,
                flat(rng.uniform(0.1, 0.9, 3)),
            )
        )
        x += span + rng.uniform(0.02, 0.4)


def _floor_clutter(rng, placer: _Placer, noise: _Noise, cams, corridor) -> list:
    """Crates, cabinets, bins and a table, placed beyond the walk as some camera sees it."""
    out = []
    for _ in range(int(rng.integers(4, 8))):
        kind = ("crate", "crate", "cabinet", "bin", "table")[rng.integers(5)]
        for _attempt in range(60):
            cam = cams[rng.integers(len(cams))]
            at = corridor[rng.integers(len(corridor))]
            away = at - cam.center[:2]
            away /= np.linalg.norm(away)
            pos = at + away * rng.uniform(1.0, 4.0) + rng.normal(0, 0.5, 2)
            yaw = placer.room.yaw + (rng.uniform(-0.4, 0.4) if rng.uniform() < 0.5 else 0.0)
            boxes = _clutter_item(rng, kind, pos, yaw, noise)
            first = boxes[0]
            if placer.accept(first):
                if all(not placer.hides(b) for b in boxes[1:]):
                    out += boxes
                    break
                placer.floor_boxes.pop()
    return out


def _clutter_item(rng, kind: str, pos, yaw: float, noise: _Noise) -> list:
    """The boxes of one piece of clutter; the first is its whole footprint."""

    def box(centre_xy, z0, half, material):
        return _Box(
            np.array([centre_xy[0], centre_xy[1], z0 + half[2]]), yaw, np.asarray(half), material
        )

    if kind == "crate":
        half = rng.uniform([0.15, 0.15, 0.12], [0.35, 0.35, 0.3])
        colour = np.clip(
            _hsv(rng.uniform(0.07, 0.1), rng.uniform(0.35, 0.55), rng.uniform(0.45, 0.7)), 0, 1
        )
        boxes = [box(pos, 0.0, half, _crate(colour, noise, half))]
        if rng.uniform() < 0.5:
            h2 = half * rng.uniform(0.6, 0.9, 3)
            boxes.append(box(pos, 2 * half[2], h2, _crate(colour * 0.95, noise, h2)))
        return boxes
    if kind == "cabinet":
        half = np.array([rng.uniform(0.25, 0.45), rng.uniform(0.22, 0.3), rng.uniform(0.45, 0.7)])
        colour = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.4), rng.uniform(0.25, 0.85)), 0, 1)
        return [box(pos, 0.0, half, _cabinet(colour, colour * 0.9, noise, 2 * half[0] / 2))]
    if kind == "bin":
        half = np.array([0.18, 0.18, rng.uniform(0.22, 0.3)])
        return [box(pos, 0.0, half, _paint(rng.uniform(0.1, 0.8, 3), noise))]
    half = np.array([rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.45), 0.02])
    height = rng.uniform(0.7, 0.76)
    wood = np.clip(
        _hsv(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.75)), 0, 1
    )
    c, s = np.cos(yaw), np.sin(yaw)
    boxes = [box(pos, height - 0.04, half, _paint(wood, noise, 0.05))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * (half[0] - 0.04), sy * (half[1] - 0.04)
            leg = pos + np.array([c * lx - s * ly, s * lx + c * ly])
            boxes.append(
                box(leg, 0.0, [0.02, 0.02, (height - 0.04) / 2], _paint((0.15, 0.15, 0.16), noise))
            )
    return boxes


# ----------------------------------------------------------------------------------
# stress options (stress.py): the second room and the occluder


def _stress_scene(
    scene: _Scene, person: _Person, stress: Stress, seed: int, cams, states, feet
) -> None:
    """Apply the scene's stress options to a drawn plan, each from its own stream."""
    if stress.room == 2:
        rng = stress.rng(seed, "room")
        person.light = _room2_light(rng)
        scene.room.material = _room2_material(rng, _Noise(rng))
    if stress.occluder is not None:
        rng = stress.rng(seed, "occluder")
        cam = next(c for c in cams if c.name == stress.occluder)
        corridor = np.concatenate([states[:, :2], feet[0][:, 0, :2], feet[0][:, 1, :2]])
        scene.occluder = _place_occluder(rng, cam, scene, corridor, states[:, :2])
        scene.occluder_camera = cam.name


def _room2_light(rng) -> _Light:
    """A lower, harder key light (less ambient) of another colour.

    Cool daylight or warm tungsten.
    """
    elevation = rng.uniform(np.radians(32), np.radians(45))
    azimuth = rng.uniform(0, 2 * np.pi)
    if rng.uniform() < 0.5:
        colour = np.array([rng.uniform(0.82, 0.9), rng.uniform(0.92, 0.97), 1.0])
    else:
        colour = np.array([1.0, rng.uniform(0.8, 0.86), rng.uniform(0.62, 0.7)])
    return _Light(
        direction=np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        ),
        colour=colour,
        ambient=rng.uniform(0.32, 0.42),
        diffuse=rng.uniform(0.62, 0.75),
    )


def _room2_material(rng, noise: _Noise) -> Material:
    """Brick on two facing walls, striped wallpaper on the others, carpet or a chequered floor."""
    brick = np.clip(
        _hsv(rng.uniform(0.0, 0.06), rng.uniform(0.45, 0.7), rng.uniform(0.45, 0.7)), 0, 1
    )
    mortar = np.clip(
        _hsv(rng.uniform(0.08, 0.14), rng.uniform(0.05, 0.2), rng.uniform(0.7, 0.85)), 0, 1
    )
    hue = rng.uniform()
    paper = [
        np.clip(_hsv(hue, rng.uniform(0.3, 0.6), value), 0, 1)
        for value in rng.uniform([0.45, 0.7], [0.6, 0.9])
    ]
    stripe = rng.uniform(0.06, 0.15)  # width of one wallpaper stripe, metres
    brick_axis = int(rng.integers(2))  # walls 2 axis, 2 axis + 1 are brick
    table = rng.normal(0, 1, (64, 64)).astype(np.float32)
    carpet = rng.uniform() < 0.5
    floor = np.clip(_hsv(rng.uniform(), rng.uniform(0.3, 0.7), rng.uniform(0.25, 0.55)), 0, 1)
    tile = rng.uniform(0.35, 0.6)
    dark = np.array([0.1, 0.1, 0.11]) * rng.uniform(0.8, 1.2)
    light = np.array([0.85, 0.85, 0.82]) * rng.uniform(0.9, 1.05)
    trim = np.clip(
        _hsv(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.2, 0.45)), 0, 1
    )
    ceiling = np.array([0.88, 0.88, 0.9])
    panel = rng.uniform(1.2, 2.0)
    course, length, joint = 0.075, 0.22, 0.01  # brick course height, brick length, mortar joint

    def material(face, a, b):
        out = np.empty((a.size, 3), dtype=np.float32)
        for f in range(4):
            on = face == f
            if not on.any():
                continue
            aa, bb = a[on], b[on]
            if f // 2 == brick_axis:
                row = np.floor(bb / course).astype(np.int64)
                shifted = aa + (row % 2) * (length / 2)
                col_i = np.floor(shifted / length).astype(np.int64)
                col = (
                    brick
                    * (1 + 0.12 * table[row % 64, col_i % 64] + 0.05 * noise(aa, bb, 0.5))[:, None]
                )
                gap = (bb % course < joint) | (shifted % length < joint)
                col = np.where(
                    gap[:, None], mortar * (1 + 0.04 * noise(aa, bb, 0.3))[:, None], col
                )
            else:
                band = (aa / stripe) % 1.0 < 0.5
                col = (
                    np.where(band[:, None], paper[0], paper[1])
                    * (1 + 0.02 * noise(aa, bb, 0.8))[:, None]
                )
            out[on] = np.where((bb < 0.12)[:, None], trim, col)
        on = face == 4
        aa, bb = a[on], b[on]
        if carpet:
            col = (
                floor
                * (1 + 0.15 * noise(aa, bb, 0.6) + 0.05 * noise(aa, bb, 3.0, coarse=True))[:, None]
            )
        else:
            odd = (np.floor(aa / tile) + np.floor(bb / tile)) % 2 == 1
            col = np.where(odd[:, None], dark, light) * (1 + 0.03 * noise(aa, bb, 0.8))[:, None]
        out[on] = col
        on = face == 5
        aa, bb = a[on], b[on]
        lamp = (np.abs((aa / panel) % 1.0 - 0.5) < 0.1) & (np.abs((bb / panel) % 1.0 - 0.5) < 0.1)
        # the ceiling faces away from the key light: its lamps and their bounce light it
        plaster = 1.5 * ceiling * (1 + 0.02 * noise(aa, bb, 0.8))[:, None]
        out[on] = np.where(lamp[:, None], np.float32(3.0), plaster)
        return out

    return material


def _place_occluder(rng, cam, scene: _Scene, corridor: np.ndarray, pelvis: np.ndarray) -> _Box:
    """A floor-to-ceiling pole on the line from ``cam`` to a point of the walk's middle half.

    It stands at least 0.5 m from the walk (the person passes behind it, never through
    it), 1 m from the camera and 5 cm from every other object's footprint.
    """
    noise = _Noise(rng)
    colour = np.clip(_hsv(rng.uniform(), rng.uniform(0.2, 0.7), rng.uniform(0.25, 0.85)), 0, 1)
    room = scene.room
    height = 2 * room.half[2] - 0.002  # clear of the floor and ceiling planes
    cam_xy = cam.center[:2]
    for _ in range(400):
        target = pelvis[int(round(rng.uniform(0.25, 0.75) * (len(pelvis) - 1)))]
        side = rng.uniform(0.08, 0.14)
        pos = cam_xy + rng.uniform(0.25, 0.75) * (target - cam_xy)
        yaw = float(np.arctan2(*(target - cam_xy)[::-1])) + rng.uniform(-0.3, 0.3)
        pole = _Box(
            np.array([pos[0], pos[1], 0.001 + height / 2]),
            yaw,
            np.array([side / 2, side / 2, height / 2]),
            _paint(colour, noise, 0.04),
        )
        local = (pole.corners()[:, :2] - room.centre[:2]) @ room.rotation[:2, :2]
        if (
            np.linalg.norm(pos - cam_xy) < 1.0
            or pole.footprint_distance(corridor).min() < 0.5
            or not np.all(np.abs(local) < room.half[:2] - 0.05)
            or any(b.footprint_distance(pos[None])[0] < side + 0.05 for b in scene.boxes)
        ):
            continue
        return pole
    raise RuntimeError(f"no place for an occluder in front of {cam.name}")
