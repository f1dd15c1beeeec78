"""Object segmentation from depth and colour above the floor.

Pixels higher than `min_height` above the floor plane (and, lower down to
`colour_min_height`, those whose colour the floor does not show: a thin object lying
flat has its top inside the depth noise) are cut into pieces
along depth discontinuities and colour edges, labelled by 4-connected
components, and the cut pixels are given back to the neighbour they match.
Small fragments that touch a bigger piece without a depth step (texture,
highlights) are merged into it. A carried object therefore stays its own
piece wherever its colour or depth differs from the gripper's; deciding which
pieces are the robot is left to the caller (the classifier and the detector).

Thresholds are metric (metres, square metres of visible surface), so the same
parameters serve any image size.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from agents.perception.geometry import FloatArray

IntImage = NDArray[np.int32]
BoolImage = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class SegmentationParams:
    min_height: float = 0.012  # m above the floor plane; below it a pixel is floor
    max_height: float = 2.5  # m; higher is not an object on this site (ceiling, camera rig)
    depth_jump_abs: float = 0.025  # m between neighbours: a step, not a surface
    depth_jump_rel: float = 0.015  # of the depth; slanted surfaces far away step more per pixel
    chroma_jump: float = 0.12  # L1 difference of rgb/(r+g+b) between neighbours: another hue
    brightness_ratio: float = 2.5  # brighter/darker neighbour: another surface, not shading
    dark: float = 45.0  # r+g+b below this has no reliable hue
    min_area_m2: float = 3e-4  # visible surface; a smaller piece is noise (1-2 px at 3 m)
    fragment_area_m2: float = 0.01  # a piece this small may be texture on a bigger one ...
    fragment_enclosed: float = 0.5  # ... if that one holds this much of its outline
    blur: bool = False  # 3x3 box blur before colour edges (noisy cameras); it opens corners
    # m; 0 = off. Between this and min_height a pixel is an object's where its colour is not
    # the floor's: a thin object lying flat (a wrench, 18 mm) has its top inside the depth
    # noise that sets min_height, but not the floor's colour.
    colour_min_height: float = 0.004
    floor_chroma_margin: float = 3.0  # x the floor's own p99 chroma distance from its median
    floor_chroma_min: float = 0.004  # L1 chromaticity: never closer to the floor than this
    floor_brightness_margin: float = 1.1  # beyond the floor's p0.5-p99.5 brightness by this


@dataclass(frozen=True, slots=True)
class Segment:
    label: int
    pixels: NDArray[np.int64]  # flat indices into the image
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive), pixels
    area_m2: float
    floor_contact: int  # pixels where it meets the floor without a depth step

    @property
    def on_floor(self) -> bool:
        return self.floor_contact > 0


@dataclass(frozen=True, slots=True)
class Segmentation:
    labels: IntImage  # (H, W), -1 = floor, background or unassigned
    segments: list[Segment]
    foreground: BoolImage
    neighbours: dict[int, set[int]]  # label -> labels of the pieces it touches in the image


def segment_objects(
    rgb: NDArray[np.uint8],
    depth: NDArray[np.floating],
    heights: FloatArray,
    valid: BoolImage,
    K: FloatArray,
    params: SegmentationParams | None = None,
) -> Segmentation:
    """Cut the above-floor pixels into objects. `heights` above the floor, NaN where invalid."""
    p = params or SegmentationParams()
    h, w = depth.shape
    z = np.where(valid, depth, 0.0).astype(np.float32)
    # Colour edges compare hue (chromaticity), not intensity: the faces of one object
    # differ in shading, two objects in hue (or by far in brightness).
    colour = (cv2.blur(rgb, (3, 3)) if p.blur else rgb).astype(np.float32)
    # the channels added one by one: a sum over the last axis of 3 is several times slower
    bright = colour[..., 0] + colour[..., 1] + colour[..., 2] + 1.0
    chroma = colour[..., :2] / bright[..., None]  # r and g; b = 1 - r - g
    with np.errstate(invalid="ignore"):
        fg = valid & (heights > p.min_height) & (heights < p.max_height)
        low = np.zeros((h, w), dtype=bool)
        if p.colour_min_height > 0:
            low = valid & (heights > p.colour_min_height) & ~fg
            if low.any():
                surely_floor = valid & (np.abs(heights) < p.colour_min_height)
                candidates = np.flatnonzero(low)
                unlike = _unlike_floor(
                    chroma.reshape(-1, 2)[candidates],
                    bright.ravel()[candidates],
                    chroma,
                    bright,
                    surely_floor,
                    p,
                )
                low.ravel()[candidates[~unlike]] = False
                fg |= low

    # A cut between 4-neighbours marks one pixel of the pair: the farther one for a
    # depth step (the near object keeps its outline), the lower/right one for colour.
    # Every cut pair then has a marked pixel, so no 4-path crosses a cut.
    marked = np.zeros((h, w), dtype=bool)
    # depth steps between 4-neighbours, per axis; computed once, they serve the cuts, the
    # floor contact and the fragment merging alike (each else a pass over the image)
    steps = (~_continuous(*_pairs(z, 0), p), ~_continuous(*_pairs(z, 1), p))
    for axis in (0, 1):
        za, zb = _pairs(z, axis)
        step = steps[axis]
        ca, cb = _pairs(chroma, axis)
        ba, bb = _pairs(bright, axis)
        dc = ca - cb
        # L1 over r, g, b chromaticity; the b difference is -(dr + dg)
        d_chroma = np.abs(dc[..., 0]) + np.abs(dc[..., 1]) + np.abs(dc[..., 0] + dc[..., 1])
        hue = (d_chroma > p.chroma_jump) & (np.minimum(ba, bb) > p.dark)
        ratio = np.maximum(ba, bb) > p.brightness_ratio * np.minimum(ba, bb)
        # Between two pixels of a thin lying object its colour parts (a wrench's handle and
        # steel head) stay one piece: without height to tell them apart, hue would split it.
        la, lb = _pairs(low, axis)
        cedge = (hue | ratio) & ~(la & lb)
        ma, mb = _pairs(marked, axis)
        # views into `marked`: writing through them marks the pixels
        ma |= step & (za > zb)
        mb |= (step & (zb >= za)) | (cedge & ~step)

    # An object standing on the floor meets it without a depth step along its
    # contact line; a lifted (carried) one is ringed by steps.
    contact = np.zeros((h, w), dtype=bool)
    floor = valid & ~fg
    for axis in (0, 1):
        fa, fb = _pairs(fg, axis)
        la, lb = _pairs(floor, axis)
        smooth = ~steps[axis]
        ca, cb = _pairs(contact, axis)
        ca |= fa & lb & smooth
        cb |= fb & la & smooth

    core = fg & ~marked
    n, labels_cv = cv2.connectedComponents(core.astype(np.uint8), connectivity=4, ltype=cv2.CV_32S)
    labels: IntImage = (labels_cv - 1).astype(np.int32)  # background 0 -> -1
    labels[~core] = -1
    labels = _reassign_cut_pixels(labels, fg & marked, z, p, passes=2)
    labels = _merge_fragments(labels, z, steps, n - 1, K, p)
    return _collect(labels, z, K, p, fg, contact)


def _unlike_floor(
    chroma_px: NDArray[np.floating],
    bright_px: NDArray[np.floating],
    chroma: NDArray[np.floating],
    bright: NDArray[np.floating],
    floor: BoolImage,
    p: SegmentationParams,
) -> BoolImage:
    """Which of the pixels `chroma_px` (N, 2), `bright_px` (N,) have a hue or brightness
    the floor of this frame does not show (its texture varies in brightness, little in
    hue), measured on the image's pixels surely floor. Only the candidates are compared:
    a few percent of the image, where the whole image costs milliseconds."""
    sample = floor[::2, ::2]
    if sample.sum() < 100:
        return np.zeros(len(bright_px), dtype=bool)
    floor_chroma = chroma[::2, ::2][sample]
    floor_bright = bright[::2, ::2][sample]
    centre = np.median(floor_chroma, axis=0)
    tol = max(p.floor_chroma_min, p.floor_chroma_margin * _percentile_99(floor_chroma - centre))
    dc = chroma_px - centre
    dist = np.abs(dc[:, 0]) + np.abs(dc[:, 1]) + np.abs(dc[:, 0] + dc[:, 1])
    lo, hi = np.percentile(floor_bright, (0.5, 99.5))
    m = p.floor_brightness_margin
    out: BoolImage = (
        ((dist > tol) & (bright_px > p.dark)) | (bright_px < lo / m) | (bright_px > hi * m)
    )
    return out


def _percentile_99(dc: FloatArray) -> float:
    """The 99th percentile of the L1 chromaticity distance of (N, 2) r, g differences."""
    dist = np.abs(dc[:, 0]) + np.abs(dc[:, 1]) + np.abs(dc[:, 0] + dc[:, 1])
    return float(np.percentile(dist, 99))


def _pairs(a: NDArray, axis: int) -> tuple[NDArray, NDArray]:
    if axis == 0:
        return a[:-1], a[1:]
    return a[:, :-1], a[:, 1:]


def _continuous(za: NDArray, zb: NDArray, p: SegmentationParams) -> NDArray[np.bool_]:
    return np.abs(za - zb) <= np.maximum(p.depth_jump_abs, p.depth_jump_rel * np.maximum(za, zb))


def _reassign_cut_pixels(
    labels: IntImage, todo: BoolImage, z: NDArray[np.float32], p: SegmentationParams, passes: int
) -> IntImage:
    """Give each cut foreground pixel the label of its depth-closest labelled 4-neighbour."""
    h, w = labels.shape
    for _ in range(passes):
        ys, xs = np.nonzero(todo & (labels < 0))
        if len(ys) == 0:
            break
        best = np.full(len(ys), -1, dtype=np.int32)
        best_dz = np.full(len(ys), np.inf, dtype=np.float32)
        for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            ny, nx = ys + dy, xs + dx
            inside = (ny >= 0) & (ny < h) & (nx >= 0) & (nx < w)
            ny, nx = np.clip(ny, 0, h - 1), np.clip(nx, 0, w - 1)
            lab = labels[ny, nx]
            dz = np.abs(z[ny, nx] - z[ys, xs])
            ok = inside & (lab >= 0) & _continuous(z[ny, nx], z[ys, xs], p) & (dz < best_dz)
            best[ok], best_dz[ok] = lab[ok], dz[ok]
        if not (best >= 0).any():
            break
        labels = labels.copy()
        labels[ys, xs] = best
    return labels


def _areas(labels: IntImage, z: NDArray[np.float32], K: FloatArray, n: int) -> FloatArray:
    """Visible surface per label, m^2: a pixel at depth z covers (z/fx)(z/fy) facing the camera."""
    sel = labels >= 0
    zz = z[sel].astype(np.float64)
    return np.bincount(labels[sel], weights=zz * zz, minlength=n) / (K[0, 0] * K[1, 1])


def _merge_fragments(
    labels: IntImage,
    z: NDArray[np.float32],
    steps: tuple[BoolImage, BoolImage],
    n: int,
    K: FloatArray,
    p: SegmentationParams,
) -> IntImage:
    """Merge texture fragments into the piece that encloses them.

    A piece smaller than `fragment_area_m2` whose outline runs, for at least
    `fragment_enclosed` of its length, along one bigger piece without a depth step
    is a patch of that piece (a printed pattern, a highlight). A small object
    touching another (a pencil in the gripper) shares only a little of its
    outline, so it stays its own piece.
    `steps`: the depth steps between 4-neighbours along axis 0 and axis 1.
    """
    if n <= 1:
        return labels
    area = _areas(labels, z, K, n)
    small = area < p.fragment_area_m2
    if not small.any():
        return labels
    a_list, b_list, outline = [], [], np.zeros(n, dtype=np.int64)
    for axis in (0, 1):
        la, lb = _pairs(labels, axis)
        differ = la != lb
        outline += np.bincount(la[differ & (la >= 0)], minlength=n)
        outline += np.bincount(lb[differ & (lb >= 0)], minlength=n)
        sel = differ & (la >= 0) & (lb >= 0) & ~steps[axis]
        a_list.append(la[sel])
        b_list.append(lb[sel])
    # image borders count as outline too: a piece cut by the frame edge is not enclosed
    for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
        outline += np.bincount(edge[edge >= 0], minlength=n)
    a = np.concatenate(a_list)
    b = np.concatenate(b_list)
    if len(a) == 0:
        return labels
    pair = np.concatenate([a, b]).astype(np.int64) * n + np.concatenate([b, a])
    keys, counts = np.unique(pair, return_counts=True)
    src, dst = keys // n, keys % n
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    for frag in np.argsort(area):  # smallest first
        if not small[frag]:
            break
        sel = src == frag
        if not sel.any():
            continue
        k = int(np.argmax(counts[sel]))
        target, shared = int(dst[sel][k]), int(counts[sel][k])
        if shared < p.fragment_enclosed * outline[frag] or area[target] <= area[frag]:
            continue
        ra, rb = find(int(frag)), find(target)
        if ra != rb:
            parent[ra] = rb
            area[rb] += area[ra]
    roots = parent
    while True:  # pointer jumping: every label straight to its root, no Python loop
        up = roots[roots]
        if np.array_equal(up, roots):
            break
        roots = up
    out = labels.copy()
    sel_px = out >= 0
    out[sel_px] = roots[out[sel_px]]
    return out


def _collect(
    labels: IntImage,
    z: NDArray[np.float32],
    K: FloatArray,
    p: SegmentationParams,
    fg: BoolImage,
    contact: BoolImage,
) -> Segmentation:
    h, w = labels.shape
    flat = labels.ravel()
    idx = np.flatnonzero(flat >= 0)
    lab = flat[idx]
    order = np.argsort(lab, kind="stable")
    idx, lab = idx[order], lab[order]
    _, starts = np.unique(lab, return_index=True)
    ends = np.append(starts[1:], len(lab))
    if len(lab) == 0:
        return Segmentation(labels=_no_pieces(h, w), segments=[], foreground=fg, neighbours={})
    zz = z.ravel()[idx].astype(np.float64)
    zz *= zz
    scale = 1.0 / (K[0, 0] * K[1, 1])
    # per label at once (the pixels are sorted by label): area, box, floor contact
    ys, xs = np.divmod(idx, w)
    areas = np.add.reduceat(zz, starts) * scale
    x0, x1 = np.minimum.reduceat(xs, starts), np.maximum.reduceat(xs, starts) + 1
    y0, y1 = np.minimum.reduceat(ys, starts), np.maximum.reduceat(ys, starts) + 1
    contacts = np.add.reduceat(contact.ravel()[idx].astype(np.int64), starts)
    keep = np.flatnonzero(areas >= p.min_area_m2)
    out = _no_pieces(h, w)
    out_flat = out.ravel()
    segments: list[Segment] = []
    for new, k in enumerate(keep.tolist()):
        pix = idx[starts[k] : ends[k]]
        out_flat[pix] = new
        segments.append(
            Segment(
                label=new,
                pixels=pix,
                box=(int(x0[k]), int(y0[k]), int(x1[k]), int(y1[k])),
                area_m2=float(areas[k]),
                floor_contact=int(contacts[k]),
            )
        )
    return Segmentation(labels=out, segments=segments, foreground=fg, neighbours=_neighbours(out))


def _no_pieces(h: int, w: int) -> IntImage:
    """A label image with no piece in it."""
    return np.full((h, w), -1, dtype=np.int32)


def _neighbours(labels: IntImage) -> dict[int, set[int]]:
    """Pieces that touch in the image (4-neighbours), with or without a depth step."""
    n = int(labels.max()) + 1
    keys = []
    for axis in (0, 1):
        la, lb = _pairs(labels, axis)
        sel = (la != lb) & (la >= 0) & (lb >= 0)
        keys.append(la[sel].astype(np.int64) * n + lb[sel])
    out: dict[int, set[int]] = {}
    for key in np.unique(np.concatenate(keys)).tolist():
        a, b = divmod(key, n)
        out.setdefault(a, set()).add(b)
        out.setdefault(b, set()).add(a)
    return out
