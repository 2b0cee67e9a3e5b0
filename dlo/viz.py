"""Overlays for a person to look at (PNG), drawn with OpenCV."""

from __future__ import annotations

import cv2
import numpy as np

from dlo.artifacts import write_bytes_atomic


def palette(n: int) -> np.ndarray:
    """n well-separated RGB colours (golden-ratio hues)."""
    hues = (np.arange(n) * 0.618033988749895) % 1.0
    hsv = np.stack([hues * 179, np.full(n, 200), np.full(n, 255)], -1).astype(np.uint8)[None]
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]


def blend_labels(rgb: np.ndarray, labels: np.ndarray, alpha: float = 0.55) -> np.ndarray:
    """Colour each label >= 0 over the image."""
    out = rgb.astype(np.float64).copy()
    n = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0
    colours = palette(max(n, 1)).astype(np.float64)
    mask = labels >= 0
    out[mask] = (1 - alpha) * out[mask] + alpha * colours[labels[mask]]
    return out.round().astype(np.uint8)


def put_label(img: np.ndarray, text: str, xy, colour=(255, 255, 255)) -> None:
    """Text with a dark outline, legible on any background. The outline is the same text drawn
    shifted by a pixel each way: OpenCV 5 draws thicker text wider, so a thick dark copy under the
    thin one no longer lines up with it (every label read doubled)."""
    x, y = int(xy[0]), int(xy[1])
    for dx, dy in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cv2.putText(img, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)


def encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def save_png(path, rgb: np.ndarray) -> None:
    write_bytes_atomic(path, encode_png(rgb))


def depth_to_rgb(depth: np.ndarray) -> np.ndarray:
    valid = np.isfinite(depth)
    if not valid.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    lo, hi = np.percentile(depth[valid], [1, 99])
    g = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap(((1 - np.nan_to_num(g, nan=1.0)) * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    img[~valid] = 0
    return img


def background(rgb: np.ndarray, depth: np.ndarray | None) -> np.ndarray:
    """What to draw an overlay on: the RGB image, or the depth where the RGB carries nothing (a
    depth-only frame's uniform grey)."""
    if depth is not None and depth.size and rgb.size and (rgb == rgb.flat[0]).all():
        valid = np.isfinite(depth)
        if not valid.any():
            return rgb
        lo, hi = np.percentile(depth[valid], [1, 99])
        grey = np.clip((hi - depth) / max(hi - lo, 1e-6), 0, 1) * 200 + 30  # brighter = nearer
        grey = np.where(valid, grey, 0).astype(np.uint8)
        return np.repeat(grey[..., None], 3, axis=2)
    return rgb


def truth_overlay(rgb, depth, cable_ids, pixels_by_cable, top_layer) -> np.ndarray:
    """Left: RGB with each cable's mask coloured and its visible centreline drawn, top-layer cables
    labelled with their id in white (others grey). Right: the depth image (black = no data)."""
    img = blend_labels(rgb, cable_ids.astype(np.int64))
    for cable, uv in pixels_by_cable.items():
        img[uv[:, 1].astype(int), uv[:, 0].astype(int)] = (255, 255, 255)
    for cable, uv in pixels_by_cable.items():
        if len(uv):
            mid = uv[len(uv) // 2]
            put_label(img, str(cable), mid + 4, (255, 255, 255) if cable in top_layer else (150, 150, 150))
    return np.hstack([img, depth_to_rgb(depth)])


def muted(rgb: np.ndarray) -> np.ndarray:
    """The image in dim grey: context for colours drawn over it, which then stand out whatever
    the cables' own colour (orange masks over orange cables could not be told apart)."""
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float64)
    return np.repeat((40 + 0.45 * grey)[..., None], 3, axis=2).round().astype(np.uint8)


def segmentation_overlay(rgb, masks, prompts, top_layer) -> np.ndarray:
    """Kept masks in full colour by id over the image in dim grey, each outlined and numbered in its
    colour; the top layer outlined in yellow, prompts as white dots."""
    labels = np.full(rgb.shape[:2], -1, np.int64)
    for k in range(len(masks) - 1, -1, -1):  # the best mask on top
        labels[masks[k]] = k
    img = blend_labels(muted(rgb), labels, 0.8)
    colours = palette(max(len(masks), 1))
    contours, _ = cv2.findContours(top_layer.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, contours, -1, (255, 255, 0), 1)
    for k, m in enumerate(masks):
        outline, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, outline, -1, tuple(int(c) for c in colours[k]), 1)
    for x, y in np.round(prompts).astype(int):
        cv2.circle(img, (int(x), int(y)), 3, (255, 255, 255), -1)
    for k, m in enumerate(masks):
        ys, xs = np.nonzero(m)
        if len(xs):
            i = len(xs) // 2
            put_label(img, str(k), (xs[i] + 4, ys[i]), tuple(int(c) for c in colours[k]))
    return img


def grasp_overlay(rgb, intrinsics, T_world_camera, grasp, finger_rects) -> np.ndarray:
    """The chosen cable: its skeleton (yellow), its shape S projected (cyan), p_g (red), the jaw
    footprint (magenta rectangles); the alternatives' positions as small orange crosses."""
    from dlo.geometry import project

    img = rgb.copy()
    K = intrinsics.matrix()
    T = np.asarray(T_world_camera, float)
    for x, y in np.round(grasp.skeleton).astype(int):
        if 0 <= y < img.shape[0] and 0 <= x < img.shape[1]:
            img[y, x] = (255, 230, 0)
    uv, _ = project(K, T, np.asarray(grasp.shape, float))
    cv2.polylines(img, [np.round(uv).astype(np.int32)], False, (0, 230, 255), 2, cv2.LINE_AA)
    for alt in grasp.alternatives:
        (u, v), = project(K, T, np.array([alt.position]))[0]
        cv2.drawMarker(img, (int(round(u)), int(round(v))), (255, 140, 0), cv2.MARKER_CROSS, 7, 1)
    z = grasp.chosen.position[2]
    for rect in finger_rects:
        ruv, _ = project(K, T, np.column_stack([rect, np.full(len(rect), z)]))
        cv2.polylines(img, [np.round(ruv).astype(np.int32)], True, (255, 60, 255), 2, cv2.LINE_AA)
    (u, v), = project(K, T, np.array([grasp.chosen.position]))[0]
    cv2.circle(img, (int(round(u)), int(round(v))), 5, (255, 0, 0), -1)
    put_label(img, f"mask {grasp.chosen.mask}  R {grasp.chosen.r:.2f}  o_gz {np.degrees(grasp.chosen.yaw):.0f} deg",
              (8, 16))
    return img


def tactile_overlay(image, reference, contact, sensing_area) -> np.ndarray:
    """The ViTac image, its reference, and the difference (heat) with the contact region outlined
    (green), its centre (red cross) and the in-hand cable axis (yellow); ``contact`` may be None."""
    diff = np.abs(image.astype(np.float32) - reference.astype(np.float32)).sum(-1)
    heat = cv2.applyColorMap(np.clip(diff * (255.0 / max(float(diff.max()), 1.0)), 0, 255).astype(np.uint8),
                             cv2.COLORMAP_INFERNO)
    heat = cv2.cvtColor(heat, cv2.COLOR_BGR2RGB)
    if contact is not None:
        contours, _ = cv2.findContours(contact.region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(heat, contours, -1, (0, 255, 0), 1)
        from dlo.perception.tactile import gel_pitch, gel_px

        H, W = image.shape[:2]
        c = gel_px(contact.centre, sensing_area, W, H)
        a = contact.axis / gel_pitch(sensing_area, W, H)
        a = a / np.linalg.norm(a) * 0.35 * W
        cv2.line(heat, tuple(np.round(c - a).astype(int)), tuple(np.round(c + a).astype(int)), (255, 230, 0), 1,
                 cv2.LINE_AA)
        cv2.drawMarker(heat, tuple(np.round(c).astype(int)), (255, 0, 0), cv2.MARKER_CROSS, 12, 2)
        # the TCP's projection on the gel: the yellow arrow of the paper's Fig. 3b points from it
        # to the grasp centre
        o = gel_px([0.0, 0.0], sensing_area, W, H)
        cv2.arrowedLine(heat, tuple(np.round(o).astype(int)), tuple(np.round(c).astype(int)), (255, 255, 0), 1,
                        cv2.LINE_AA, tipLength=0.2)
    return np.hstack([image, reference, heat])


def held_shape_overlay(rgb, intrinsics, T_world_camera, shape, prompts=None, region=None) -> np.ndarray:
    """The held cable's mask (tinted), the prompts (white), the prompts' region (outlined), and the
    shape projected: observed stretches green, bridged ones red."""
    from dlo.geometry import project

    img = rgb.copy()
    if shape.mask.size:
        img[shape.mask] = (0.5 * img[shape.mask] + [0, 90, 110]).astype(np.uint8)
    if region is not None:
        contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, contours, -1, (255, 255, 0), 1)
    uv, z = project(intrinsics.matrix(), np.asarray(T_world_camera, float), shape.points)
    pts = np.round(uv).astype(np.int32)
    for k in range(len(pts) - 1):
        colour = (0, 220, 0) if shape.observed[k] and shape.observed[k + 1] else (255, 40, 40)
        cv2.line(img, tuple(pts[k]), tuple(pts[k + 1]), colour, 2, cv2.LINE_AA)
    for x, y in np.round(prompts if prompts is not None else np.zeros((0, 2))).astype(int):
        cv2.circle(img, (int(x), int(y)), 3, (255, 255, 255), -1)
    legend = [("green: the shape where seen", (0, 220, 0)), ("red: bridged (unseen)", (255, 40, 40)),
              ("white dots: the segmenter's prompts", (255, 255, 255)),
              ("yellow: where prompts were sought", (255, 255, 0))]
    for i, (text, colour) in enumerate(legend):
        put_label(img, text, (8, 18 + 16 * i), colour)
    return img


def shape_views(curves: list[tuple[np.ndarray, tuple[int, int, int], str]],
                marks: list[tuple[np.ndarray, tuple[int, int, int]]] = (), size: int = 360) -> np.ndarray:
    """Two orthographic views of 3D polylines (world frame): from the side (x right, z up) and
    from above (x right, y up), one scale for both, with a 5 cm bar and a legend. Like the paper's
    Fig. 4a/b: raw (green) and corrected (red) shapes, here over the truth (white)."""
    allp = np.vstack([np.asarray(c, float) for c, _, _ in curves if len(c)] + [np.asarray(m, float)[None] for m, _ in marks])
    lo, hi = allp.min(0), allp.max(0)
    centre = (lo + hi) / 2
    span = max(float((hi - lo).max()), 0.05) * 1.15
    scale = (size - 40) / span
    panels = []
    for name, (a, b) in (("side (x, z)", (0, 2)), ("top (x, y)", (0, 1))):
        img = np.full((size, size, 3), 24, np.uint8)

        def px(p, a=a, b=b):
            return np.column_stack([(p[:, a] - centre[a]) * scale + size / 2,
                                    size / 2 - (p[:, b] - centre[b]) * scale]).round().astype(np.int32)

        for pts, colour, _ in curves:
            if len(pts) > 1:
                cv2.polylines(img, [px(np.asarray(pts, float))], False, colour, 1, cv2.LINE_AA)
        for p, colour in marks:
            q = px(np.asarray(p, float)[None])[0]
            cv2.circle(img, (int(q[0]), int(q[1])), 4, colour, -1)
        bar = int(round(0.05 * scale))
        cv2.line(img, (10, size - 12), (10 + bar, size - 12), (200, 200, 200), 2)
        put_label(img, "5 cm", (14 + bar, size - 8), (200, 200, 200))
        put_label(img, name, (8, 16), (200, 200, 200))
        panels.append(img)
    out = np.hstack(panels)
    for k, (_, colour, label) in enumerate(curves):
        put_label(out, label, (size + 8, 36 + 16 * k), colour)
    return out


def save_tactile_overlay(path, frame, config=None) -> None:
    """A ViTac frame beside its reference, with the contact found in it (if any)."""
    from dlo.errors import DloError
    from dlo.perception.tactile import TactileConfig, find_contact

    try:
        contact = find_contact(frame.image, frame.reference, tuple(frame.gripper.vitac.sensing_area),
                               config or TactileConfig())
    except DloError:
        contact = None
    save_png(path, tactile_overlay(frame.image, frame.reference, contact, tuple(frame.gripper.vitac.sensing_area)))


def save_plan_overlay(path, world, shape, plan) -> None:
    """The planned TCP path beside the held cable, in three views."""
    from dlo.model.kinematics import Arm

    spec = world.robot(plan.robot)
    kin = Arm.for_robot(spec)
    dense = [a + (b - a) * f for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:]) for f in np.linspace(0, 1, 12)]
    tcp = np.array([kin.fk(q)[:3, 3] for q in dense + [plan.waypoints[-1]]])
    grasp = np.asarray(plan.T_world_grasp)[:3, 3]
    save_png(path, shape_views([(shape.points, (255, 255, 255), "held cable"), (tcp, (0, 220, 255), "TCP path")],
                               [(grasp, (255, 50, 50)), (tcp[0], (0, 220, 0))]))


def save_correction_overlay(path, visual, result) -> None:
    """The visual shape S~ and, where an imprint was found, the corrected S with its grasp point
    and the point it was matched on, in three views."""
    if result.corrected:
        save_png(path, shape_views([(visual.points, (0, 220, 0), "S~ visual (raw)"),
                                    (result.points, (255, 50, 50), "S corrected")],
                                   [(result.grasp_centre, (60, 120, 255)), (result.matched, (255, 230, 0))]))
    else:
        save_png(path, shape_views([(visual.points, (0, 220, 0), "S~ visual, uncorrected (no imprint)")], []))
