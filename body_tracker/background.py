# SPDX-License-Identifier: BSD-3-Clause
"""A background image when no frame without the person exists.

The temporal median of a sequence (thesis §5.1, :func:`mobo.temporal_median`) holds a
ghost of every part of the person that stays in place for more than half the
frames: on the shared treadmill capture the torso, shorts and stance leg.  Here the
person is masked out first: each sampled frame's person mask is the body model posed
at that frame's joints, its radii widened by ``radius_scale`` (the model is narrower
than a real person: projected width / silhouette width 0.62-0.79 on that capture),
discs at the free ends of the calves, forearms and head for the feet, hands and hair
the model lacks, and a dilation of ``margin_px``.  Each pixel's background is the
median of the frames where it is unmasked; pixels masked in every sampled frame (the
person never left them) are inpainted from their unmasked surroundings.

The joints come from the caller: the initial pose (held for every frame), or the
tracker's own estimates of later frames.  They never need to be right to the
centimetre: the mask is wide.

:attr:`MaskedBackground.ghost` estimates what is left: the share of the model's
unwidened silhouette (where the person surely is) that the background explains
(foreground by the tracker's rule: some channel differs by more than ``threshold`` of
the intensity range), averaged over the sampled frames.  Where the person wears the
background's colours it is not 0 even for a perfect background, so read it against
the plain median's figure (:func:`ghost_fraction` of ``temporal_median``).

Without any joints, :func:`stable_background` takes each pixel's value that the most
frames show while the pixel keeps still: the scene is still when uncovered, a person's
pixels change as they sway, so where the person stays for most of the frames it sees the
scene the median cannot (what the person holds still and uniformly coloured can stay).

Where no frame shows the scene behind the person, :func:`colour_ghost` finds the ghost
in an estimated background by colour instead: the pixels near the person whose colour
the first frame says is the person's (its colours inside the body model's silhouette
against the scene's around it), connected to where the person stands.  There the
background cannot tell the person from the scene, and the foreground is told by the
frame's colour alone (:class:`ColourGhost`; tracker.GHOSTS says when it is used).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import cv2
import numpy as np

from .body import BodyModel
from .camera import Camera
from .fitting import fit_body, fit_pose
from .projection import project_limbs

RADIUS_SCALE = 1.6
# foreground: some channel of the frame differs from the background by more than this share
# of the intensity range (nu of thesis §2.2.3; the background_threshold setting's default)
FOREGROUND_THRESHOLD = 0.08
COLOUR_BINS = 16  # per channel, of the colour models of :func:`colour_ghost`
GHOST_COLOUR = 0.7  # P(person | colour) of a background pixel above which it shows the person
EXTREMITY_M = {"calf": 0.16, "forearm": 0.11, "head": 0.08}  # disc radius at the far end, metres
GHOST_WARNING = 0.5  # ghost fraction above which a command warns


def differs(image: np.ndarray, background: np.ndarray, threshold: float, full_scale=255.0):
    """The foreground rule: where some channel of ``image`` differs from ``background``.

    (H, W) bool: the largest channel difference exceeds ``threshold`` of the intensity
    range, ``full_scale`` (255 for 8-bit images, 1 for the pyramids' [0, 1] levels).
    Every foreground of the package is this rule (the measurements' map counts it per
    pyramid level in a compiled loop, :func:`body_tracker.kernels.add_foreground`).
    """
    a, b = np.asarray(image), np.asarray(background)
    if a.dtype == np.uint8:  # no wrap-around in the difference
        a, b = a.astype(np.int16), b.astype(np.int16)
    diff = np.abs(a - b)
    top = diff[..., 0].copy()
    for c in range(1, diff.shape[-1]):  # numpy's max over a short last axis is slow
        np.maximum(top, diff[..., c], out=top)
    return top > threshold * full_scale


@dataclass
class MaskedBackground:
    image: np.ndarray  # (H, W, 3) uint8
    unseen: float  # fraction of the image masked in every sampled frame (inpainted)
    ghost: float  # share of the person's core the background explains (see the module docstring)
    frames: list  # the frame indices used


def posed_states(model_name: str, joints: np.ndarray) -> tuple[BodyModel, np.ndarray]:
    """Fit the body model to a joints track and pose it at every row.

    The body model fitted to the first complete row and posed at every row
    ((F, 15, 3) -> (model, (F, D) states)); each fit starts from the previous one.
    """
    model, state = fit_body(model_name, joints[0])
    states = [state]
    for j in joints[1:]:
        states.append(fit_pose(model, j, states[-1]))
    return model, np.array(states)


def person_masks(
    model: BodyModel,
    states: np.ndarray,
    camera: Camera,
    radius_scale: float = RADIUS_SCALE,
    margin_px: float | None = None,
    extremities: bool = True,
    limbs: np.ndarray | None = None,
) -> np.ndarray:
    """(F, H, W) bool: where the person may be in each of ``states`` (F, D).

    ``limbs`` (L,) bool: draw only these limbs (default: all).
    """
    h, w = camera.height, camera.width
    if margin_px is None:
        margin_px = max(2.0, 0.006 * h)
    geom = model.limb_geometry(np.asarray(states))
    geom.radii0 = geom.radii0 * radius_scale
    geom.radii1 = geom.radii1 * radius_scale
    proj = project_limbs(camera, geom)
    n = proj.normal
    a, b = proj.start_px, proj.end_px
    h0, h1 = proj.half0[..., None], proj.half1[..., None]
    quads = np.stack([a + h0 * n, b + h1 * n, b - h1 * n, a - h0 * n], axis=2)  # (F, L, 4, 2)
    ends = []
    if extremities:
        for li, limb in enumerate(model.limbs):
            r = next((m for k, m in EXTREMITY_M.items() if limb.name.endswith(k)), None)
            if r is not None and (limbs is None or limbs[li]):
                ends.append((li, r))
    # the far end's image scale, for the discs
    scale = camera.pixels_per_metre(geom.end) if ends else np.empty(0)
    masks = np.zeros((len(states), h, w), np.uint8)
    kernel = None
    if margin_px > 0:
        k = int(np.ceil(margin_px))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
    for f in range(len(states)):  # one raster per frame, not per particle: not a hot path
        m = masks[f]
        for li, quad in enumerate(quads[f]):
            if (limbs is None or limbs[li]) and np.all(np.isfinite(quad)):
                cv2.fillConvexPoly(m, np.round(quad * 16).astype(np.int32), 1, cv2.LINE_8, shift=4)
        for li, r in ends:
            c, s = b[f, li], scale[f, li]
            if np.all(np.isfinite(c)) and np.isfinite(s):
                cv2.circle(
                    m,
                    (int(round(c[0] * 16)), int(round(c[1] * 16))),
                    int(round(r * s * 16)),
                    1,
                    -1,
                    cv2.LINE_8,
                    shift=4,
                )
        if kernel is not None:
            masks[f] = cv2.dilate(m, kernel)
    return masks.astype(bool)


def masked_median(frames: list, masks: np.ndarray, rows_per_chunk: int = 64, min_seen: int = 1):
    """Per-pixel median over the frames where the pixel is unmasked.

    Returns (image uint8, unseen bool (H, W)): pixels unmasked in fewer than
    ``min_seen`` frames are inpainted (Telea) from the rest.  Vectorised: masked
    samples become NaN, a sort puts them last, and the median is taken at each
    pixel's own count.
    """
    n = len(frames)
    h, w = frames[0].shape[:2]
    out = np.zeros((h, w, 3), np.float32)
    count = (~masks).sum(axis=0)
    for r0 in range(0, h, rows_per_chunk):
        r1 = min(h, r0 + rows_per_chunk)
        stack = np.stack([f[r0:r1] for f in frames]).astype(np.float32)  # (n, rows, W, 3)
        stack[masks[:, r0:r1]] = np.nan
        stack.sort(axis=0)
        c = count[r0:r1][None, :, :, None]
        lo = np.clip((c - 1) // 2, 0, n - 1)
        hi = np.clip(c // 2, 0, n - 1)
        med = (
            0.5
            * (
                np.take_along_axis(stack, np.broadcast_to(lo, (1,) + stack.shape[1:]), 0)
                + np.take_along_axis(stack, np.broadcast_to(hi, (1,) + stack.shape[1:]), 0)
            )[0]
        )
        out[r0:r1] = np.nan_to_num(med)
    image = np.clip(np.round(out), 0, 255).astype(np.uint8)
    unseen = count < max(min_seen, 1)
    if unseen.any():
        radius = max(3, int(0.01 * max(h, w)))
        image = np.asarray(
            cv2.inpaint(image, unseen.astype(np.uint8), radius, cv2.INPAINT_TELEA), np.uint8
        )
    return image, unseen


def ghost_fraction(
    background: np.ndarray,
    frames: list,
    cores: np.ndarray,
    threshold: float = FOREGROUND_THRESHOLD,
) -> float:
    """Mean over frames of the share of ``cores`` (F, H, W) the background explains."""
    shares = []
    for img, core in zip(frames, cores):
        if not core.any():
            continue
        shares.append(float(np.mean(~differs(img, background, threshold)[core])))
    return float(np.mean(shares)) if shares else float("nan")


@dataclass(frozen=True)
class ColourGhost:
    """Where an estimated background shows the person, and the person's colours.

    ``mask`` (H, W) bool: the background's pixels that show the person; ``lut``
    (B, B, B) float32: P(person | colour) of a colour quantised to B levels per channel
    (the first frame's colours inside the person's silhouette against the scene's
    around it, equal priors).  Assumed: the light stays as it was in the first frame
    (the colours are read as the camera gives them).
    """

    mask: np.ndarray
    lut: np.ndarray

    def person(self, pixels: np.ndarray) -> np.ndarray:
        """P(person) (P,) of float colours in [0, 1] (P, 3), in the frame's channel order."""
        q = _quantised(np.rint(pixels * np.float32(255.0)))
        return self.lut[q[:, 0], q[:, 1], q[:, 2]]

    @property
    def share(self) -> float:
        return float(self.mask.mean())


def _quantised(values: np.ndarray) -> np.ndarray:
    """uint8-range colours (..., 3) -> bin indices (..., 3) of COLOUR_BINS per channel."""
    q = (np.asarray(values, np.float32) * np.float32(COLOUR_BINS / 256.0)).astype(np.int32)
    return np.clip(q, 0, COLOUR_BINS - 1)


def _colour_histogram(pixels: np.ndarray) -> np.ndarray:
    """Normalised colour histogram (B, B, B) of uint8 pixels (P, 3), half a count per bin."""
    q = _quantised(pixels)
    h = np.zeros((COLOUR_BINS,) * 3, np.float64)
    np.add.at(h, (q[:, 0], q[:, 1], q[:, 2]), 1.0)
    h += 0.5
    return h / h.sum()


def colour_ghost(
    frame: np.ndarray,
    background: np.ndarray,
    person: np.ndarray,
    wide: np.ndarray,
    threshold: float = GHOST_COLOUR,
) -> ColourGhost | None:
    """The ghost of the person in an estimated ``background``, found by colour.

    ``frame`` and ``background`` (H, W, 3) uint8 of one camera; ``person`` (H, W) bool:
    where the person surely is in ``frame`` (the body model's unwidened silhouette at a
    known pose); ``wide``: where the person may be (:func:`person_masks`' widened
    silhouette).  The scene's colours are the frame's around the person: outside
    ``wide`` in its bounding box grown by half its width to each side and a quarter of
    its height up and down (the region the person is searched in).  A background pixel
    of that region is the ghost where P(person | its colour) > ``threshold``, after an
    opening (5 px) and only in the connected parts that touch ``wide`` (a person-coloured
    thing of the scene elsewhere is not).  None where the person or the scene is not
    seen.
    """
    ys, xs = np.nonzero(wide)
    if xs.size == 0 or not person.any():
        return None
    bw, bh = int(xs.max() - xs.min()), int(ys.max() - ys.min())
    near = np.zeros_like(person)
    near[max(0, ys.min() - bh // 4) : ys.max() + bh // 4 + 1,
         max(0, xs.min() - bw // 2) : xs.max() + bw // 2 + 1] = True  # fmt: skip
    scene = near & ~wide
    if not scene.any():
        return None
    hp, hs = _colour_histogram(frame[person]), _colour_histogram(frame[scene])
    lut = (hp / (hp + hs)).astype(np.float32)
    q = _quantised(background)
    ghost = (near & (lut[q[..., 0], q[..., 1], q[..., 2]] > threshold)).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    ghost = cv2.morphologyEx(ghost, cv2.MORPH_OPEN, kernel)
    count, found = cv2.connectedComponents(ghost, connectivity=8)
    labels = np.asarray(found, dtype=np.int32)
    keep = np.zeros(count, bool)
    keep[np.unique(labels[wide & (ghost > 0)])] = True
    keep[0] = False
    return ColourGhost(mask=keep[labels], lut=lut)


STILL_TOLERANCE = 4  # intensity levels of 255: a still pixel's least tolerance (see below)


def _within(images, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(H, W) uint8 255 where every channel of ``images`` lies in [lo, hi]."""
    return cv2.inRange(images, lo, hi)


def stable_background(frames, count: int = 25, tolerance: int = STILL_TOLERANCE) -> np.ndarray:
    """A background as the value each pixel shows most often while it keeps still.

    The temporal median takes the value a pixel shows more than half the time; where a
    person stands in one place for more than half the frames (a treadmill, a balance
    test), that is the person, and the median holds a ghost of them.  The scene differs
    from the person in another way: it is still.  Its pixels change between consecutive
    frames by no more than the camera's noise and come back to the same value whenever
    the person uncovers them, while a person's pixels change as the body sways and turns
    and spread over many values.  So ``count`` pairs of consecutive frames are sampled
    over the sequence; a sample is *still* at a pixel where its pair agrees there within
    the tolerance in every channel; each pixel's background is the mean of the still
    samples that agree with the sampled value most still samples agree with.  The
    tolerance is ``tolerance`` levels, or twice the median frame-to-frame change (most
    pixels show the scene: the camera's noise) where the camera is noisier, at most four
    times ``tolerance``.  Where no sample is still at a pixel (the pixel never keeps
    still) it is the median of the samples.  What the person holds still and uniformly
    coloured (dark shorts) can stay; read :func:`ghost_fraction` against the median's.

    ``frames``: a sequence of (H, W, 3) uint8 images or a lazy one with ``len``.
    """
    n = len(frames)
    if n == 0:
        raise ValueError("no frames")
    firsts = sample_frames(max(n - 1, 1), count)
    samples = []
    for k in firsts:
        samples += [
            np.ascontiguousarray(frames[k]),
            np.ascontiguousarray(frames[min(k + 1, n - 1)]),
        ]
    changes = np.stack(
        [cv2.absdiff(samples[i], samples[i + 1]).max(axis=2) for i in range(0, len(samples), 2)]
    )
    tol = int(np.clip(2 * np.median(changes), tolerance, 4 * tolerance))
    still = [np.where(c <= tol, 255, 0).astype(np.uint8) for c in changes for _ in (0, 1)]
    h, w = samples[0].shape[:2]
    bound = np.full(samples[0].shape, tol, np.uint8)  # saturating: lo >= 0, hi <= 255

    def agreeing(ref: np.ndarray):
        lo, hi = cv2.subtract(ref, bound), cv2.add(ref, bound)
        for img, s in zip(samples, still):
            yield img, cv2.bitwise_and(_within(img, lo, hi), s)

    best = np.zeros((h, w), np.uint8)
    pick = np.zeros((h, w), np.intp)
    for i in range(0, len(samples), 2):  # a candidate value per sampled pair (its first frame)
        votes = np.zeros((h, w), np.uint8)
        for _, agree in agreeing(samples[i]):
            cv2.add(votes, 1, dst=votes, mask=agree)
        better = votes > best
        best[better], pick[better] = votes[better], i
    stack = np.stack(samples)
    ref = np.take_along_axis(stack, pick[None, :, :, None].repeat(3, axis=3), 0)[0]
    total = np.zeros((h, w, 3), np.float32)
    members = np.zeros((h, w), np.float32)
    for img, agree in agreeing(ref):
        cv2.accumulate(img, total, mask=agree)
        cv2.add(members, 1.0, dst=members, mask=agree)
    out = total / np.maximum(members, 1.0)[..., None]
    never = members == 0
    if never.any():
        out[never] = np.median(stack[:, never], axis=0)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


# how a background missing from the input is estimated from the frames
METHODS = {"median": "temporal median", "stable": "still-pixel mode"}


def estimate_method(auto: bool) -> str:
    """The default estimate of a missing background (a key of ``METHODS``).

    The still-pixel mode for an automatic start, whose foreground must show the person
    alone (the median's ghost of a person who stays draws the search onto it); the
    temporal median where the initial pose is given, whose ghost the tracker holds as the
    person (``ghost``), and which measured as well or better there
    (docs/experiments/auto-start.md, *The still-pixel mode*).
    """
    return "stable" if auto else "median"


def backgrounds_from_sets(sets, method: str, count: int = 25) -> list[np.ndarray]:
    """Each camera's background estimated from image sets by ``method`` (``METHODS``).

    ``sets``: at least two sets of images, one per camera, in time order (consecutive
    sets: the still-pixel mode compares each sampled set with the next).
    """
    if len(sets) < 2:
        raise ValueError(f"a background estimate needs at least 2 sets, got {len(sets)}")
    return [
        estimate_from_frames([s[ci] for s in sets], method, count) for ci in range(len(sets[0]))
    ]


def estimate_from_frames(frames, method: str, count: int = 25) -> np.ndarray:
    """One camera's background from its ``frames`` (a list or a lazy sequence) by ``method``."""
    from .mobo import temporal_median

    if method == "stable":
        return stable_background(frames, count=count)
    if method == "median":
        return temporal_median(frames, count=count)
    raise ValueError(
        f"unknown background estimate {method!r}; expected one of {', '.join(METHODS)}"
    )


def sample_frames(total: int, count: int) -> list[int]:
    return [
        int(k) for k in np.unique(np.linspace(0, total - 1, min(count, total)).round().astype(int))
    ]


def estimate_background(
    frames: list,
    camera: Camera,
    model: BodyModel,
    states: np.ndarray,
    *,
    radius_scale: float = RADIUS_SCALE,
    margin_px: float | None = None,
    threshold: float = FOREGROUND_THRESHOLD,
    min_seen: int = 1,
    indices=None,
) -> MaskedBackground:
    """One camera's background, the person masked out of every frame.

    The background of one camera from ``frames`` (list of (H, W, 3) uint8) with the
    person posed at ``states`` (one per frame) masked out.
    """
    if len(frames) != len(states):
        raise ValueError("one state per frame")
    masks = person_masks(model, states, camera, radius_scale, margin_px)
    image, unseen = masked_median(frames, masks, min_seen=min_seen)
    cores = person_masks(model, states, camera, 1.0, 0.0, extremities=False)
    return MaskedBackground(
        image=image,
        unseen=float(unseen.mean()),
        ghost=ghost_fraction(image, frames, cores, threshold),
        frames=list(indices) if indices is not None else list(range(len(frames))),
    )


def joints_for_frames(track, indices) -> np.ndarray:
    """A joints row for every frame index.

    A joints row for every frame index: the frame's own row, else the nearest one
    before it (the initial pose held), else the first row.
    """
    rows = []
    order = np.argsort(track.frames)
    frames, positions = track.frames[order], track.positions[order]
    for k in indices:
        i = np.searchsorted(frames, k, side="right") - 1
        rows.append(positions[max(i, 0)])
    return np.array(rows)


def _stage_image(path, image, made: list) -> Path:
    """Write ``image`` (JPEG) under a temporary name beside ``path``; return that name.

    The name starts with a dot, so it is no MoBo background (formats.md §1) while it
    waits.  Directories created for it are appended to ``made``.
    """
    from .errors import InputError

    path = Path(path)
    missing = [d for d in (path.parent, *path.parent.parents) if not d.exists()]
    path.parent.mkdir(parents=True, exist_ok=True)
    made.extend(reversed(missing))
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
    if not ok:
        raise InputError(f"{path}: cannot encode background image")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        tmp.write_bytes(data.tobytes())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


@dataclass
class CameraBackground:
    camera: str
    path: object  # the written image
    ghost: float  # masked median
    plain_ghost: float  # plain temporal median of the same frames, for comparison
    unseen: float


def write_backgrounds(
    mobo,
    subject: str,
    walk: str,
    cameras: list,
    calib,
    joints_path,
    out=None,
    count: int = 25,
    model_name: str = "full",
    radius_scale: float = RADIUS_SCALE,
    threshold: float = FOREGROUND_THRESHOLD,
    overwrite: bool = False,
) -> list[CameraBackground]:
    """Estimate and write the backgrounds of a sequence with the person present.

    The work behind ``body-tracker background``: every camera's masked-median
    background written where MoBo keeps backgrounds (``<out>/moboJpg/<subject>/bgImage/
    <camera>/backgroundImage22_00000000.jpg``; ``out`` defaults to the sequence's own
    root, so ``track`` then uses it).  Every camera's image is estimated and written
    under a temporary name in its directory first; only then are the old background
    images (``overwrite``) replaced, so a camera that fails leaves every old one as it was.
    """
    from .calibration import load_calibration
    from .errors import InputError
    from .joints import read_joints
    from .mobo import BACKGROUND_RE, MoboSequence, background_path, read_image

    calibration = load_calibration(calib)
    cams = calibration.select(cameras)
    seq = MoboSequence(mobo, subject, walk, cameras)
    out = Path(out) if out is not None else Path(mobo)
    for cam in cameras:
        d = background_path(out, subject, cam, 0).parent
        if d.is_dir() and any(BACKGROUND_RE.match(p.name) for p in d.iterdir()) and not overwrite:
            raise InputError(
                f"{d}: already holds background images (give --overwrite to replace them)"
            )
    track = read_joints(joints_path)
    indices = sample_frames(len(seq), count)
    model, states = posed_states(model_name, joints_for_frames(track, indices))
    results = []
    staged: list[tuple[Path, Path]] = []  # (temporary file, final path), one per camera
    made: list[Path] = []  # directories created here, removed again on failure
    try:
        for ci, (name, cam) in enumerate(zip(cameras, cams)):
            frames = [read_image(seq.frame_files(k)[ci]) for k in indices]
            if frames[0].shape[:2] != (cam.height, cam.width):
                raise InputError(
                    f"{seq.frame_files(indices[0])[ci]}: frame is {frames[0].shape[1]}x"
                    f"{frames[0].shape[0]}, calibration of {name} says {cam.width}x{cam.height}"
                )
            est = estimate_background(
                frames,
                cam,
                model,
                states,
                radius_scale=radius_scale,
                threshold=threshold,
                indices=indices,
            )
            cores = person_masks(model, states, cam, 1.0, 0.0, extremities=False)
            plain = np.median(np.stack(frames), axis=0).astype(np.uint8)
            path = background_path(out, subject, name, 0)
            staged.append((_stage_image(path, est.image, made), path))
            results.append(
                CameraBackground(
                    name,
                    path,
                    est.ghost,
                    ghost_fraction(plain, frames, cores, threshold),
                    est.unseen,
                )
            )
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        for d in reversed(made):
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()
        raise
    # every camera's new image is on disk: only now are the old ones replaced
    for tmp, path in staged:
        for old in path.parent.iterdir():
            if BACKGROUND_RE.match(old.name) and old.name != path.name:
                old.unlink()
        os.replace(tmp, path)
    return results
