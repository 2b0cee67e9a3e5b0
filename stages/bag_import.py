"""bag import: recorded ROS data (a real cell's, another group's) as dlo artifacts, so that the
stages run on recordings as on the simulated cell.

What a bag becomes (``what``):
  frame   one RGB-D frame (sensor_msgs/Image colour and/or depth + CameraInfo + tf): the
          ``index``-th image of the colour topic (the depth topic without colour), the depth
          image nearest it in stamp, the camera info nearest it, T_world_camera from tf.
  shapes  a ShapeSeries: every PointCloud2 message of the topic (or the ``index``-th), points as
          published, in their own frame.
  wrench  a WrenchSeries from geometry_msgs/WrenchStamped.
  joints  a JointSeries from sensor_msgs/JointState.
Topics are found by message type where that is unambiguous; anything else is an InputError that
lists the bag's topics.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from dlo import bags
from dlo.artifacts import Artifact
from dlo.config import field
from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.images import undistort
from dlo.schema import Frame, JointSeries, ShapeSeries, WrenchSeries

# The message types each kind of import reads.
KINDS = {"frame": (bags.IMAGE, bags.COMPRESSED_IMAGE, bags.CAMERA_INFO), "shapes": (bags.POINTCLOUD2,), "wrench": (bags.WRENCH,),
         "joints": (bags.JOINT_STATE,)}


@dataclasses.dataclass
class BagImportConfig:
    world_frame: str = field("world", "frame: the tf frame T_world_camera is looked up from")
    camera_height: float = field(
        1.0, "frame: without a tf path from world_frame to the camera, the camera is taken as looking "
        "straight down from this height over the world origin, m (frame import's assumption)", gt=0)
    sync_tolerance: float = field(
        0.02, "frame: largest stamp difference between the colour image and the depth image paired "
        "with it, s (unsynchronised 30 Hz streams differ by up to 17 ms)")
    depth_unit: float = field(0.001, "frame: metres per unit of a 16UC1 depth image (REP 118: mm)")


@dataclasses.dataclass
class Imported:
    artifact: Artifact
    what: str
    topics: list[str]  # the topics read
    notes: list[str]  # assumptions made and data left out, for the user to see


def kind_of(msgtype: str) -> str | None:
    return next((k for k, types in KINDS.items() if msgtype in types), None)


def bag_import(bag: bags.BagReader, config: BagImportConfig, what: str | None = None, topics: list[str] = (),
               index: int | None = None, camera: str | None = None) -> Imported:
    """``bag`` open; ``what`` one of KINDS or None (from the topics, or the bag's only kind);
    ``index`` into the main topic's messages in recorded order (negative: from the end)."""
    if what is not None and what not in KINDS:
        raise InputError(f"--as {what!r}: expected one of {', '.join(KINDS)}")
    topics = list(dict.fromkeys(topics))
    for name in topics:
        t = bag.topic(name)
        k = kind_of(t.msgtype)
        if k is None:
            raise InputError(f"topic {name} is {t.msgtype}; bag import reads "
                             f"{', '.join(sorted({m for ms in KINDS.values() for m in ms}))} "
                             f"(and tf by itself, for a frame's pose)")
        if what is not None and k != what:
            raise InputError(f"topic {name} is {t.msgtype}; --as {what} reads {' or '.join(KINDS[what])}")
        if t.count == 0:
            raise InputError(f"{bag.path}: topic {name} has no message")
    if what is None:
        found = sorted({kind_of(bag.topic(n).msgtype) for n in topics})
        if len(found) > 1:
            raise InputError(f"the topics given hold {' and '.join(found)}; give topics of one kind, or --as")
        if not found:
            present = {k: [n for t in KINDS[k] for n in bag.of_type(t)] for k in KINDS}
            present = {k: v for k, v in present.items() if v}
            if not present:
                raise InputError(f"{bag.path}: nothing to import; its topics: {bag.listing()}")
            if len(present) > 1:
                raise InputError(f"{bag.path} holds " + "; ".join(f"{k} ({', '.join(v)})" for k, v in present.items())
                                 + ": choose with --as or --topic")
            found = list(present)
        what = found[0]
    if what == "frame":
        return _frame(bag, config, topics, index, camera)
    return _series(bag, what, topics, index)


def _only(bag: bags.BagReader, candidates: list[str], role: str) -> str | None:
    if len(candidates) > 1:
        raise InputError(f"{bag.path}: several {role} topics ({', '.join(candidates)}); choose one with --topic")
    return candidates[0] if candidates else None


def _pick(bag: bags.BagReader, topic: str, index: int | None):
    """The index-th message (0 when None) of a topic in recorded order, decoded."""
    n = bag.topic(topic).count
    i = 0 if index is None else index
    if not -n <= i < n:
        raise InputError(f"--index {i}: topic {topic} has {n} message{'s' * (n != 1)}")
    i %= n
    for k, (_, _, data) in enumerate(bag.raw([topic])):
        if k == i:
            return i, n, bag.decode(topic, data)
    raise InputError(f"{bag.path}: topic {topic} holds fewer messages than its index says ({n})")


def _nearest(bag: bags.BagReader, topic: str, t_ns: int):
    """The message of a topic whose header stamp is nearest t_ns."""
    best, best_dt = None, None
    for _, _, msg in bag.messages([topic]):
        dt = abs(bags.stamp_ns(msg.header) - t_ns)
        if best_dt is None or dt < best_dt:
            best, best_dt = msg, dt
    if best is None:
        raise InputError(f"{bag.path}: topic {topic} has no message")
    return best, best_dt


def _namespace(topic: str) -> str:
    """The namespace of a topic, an image_transport topic's (.../image_raw/compressed) that of its raw image."""
    for transport in ("/compressed", "/compressedDepth"):
        topic = topic.removesuffix(transport)
    return topic.rsplit("/", 1)[0]


def _decode_image(topic: str, msg, config: BagImportConfig) -> np.ndarray:
    try:
        return bags.image_to_array(msg, config.depth_unit)[1]
    except InputError as e:
        raise InputError(f"topic {topic}: {e}") from None


def _frame(bag: bags.BagReader, config: BagImportConfig, topics: list[str], index: int | None,
           camera: str | None) -> Imported:
    notes: list[str] = []
    image_types = (bags.IMAGE, bags.COMPRESSED_IMAGE)
    given_images = [n for n in topics if bag.topics[n].msgtype in image_types]
    given_info = [n for n in topics if bag.topics[n].msgtype == bags.CAMERA_INFO]
    given: dict[str, list[str]] = {"rgb": [], "depth": []}
    found: dict[str, list[str]] = {"rgb": [], "depth": []}
    for name in bag.of_type(bags.IMAGE) + bag.of_type(bags.COMPRESSED_IMAGE):
        role, enc = bags.message_image_role(bag.first(name))
        if role is None:
            if name in given_images:
                raise InputError(f"topic {name}: image encoding {enc!r} is not read here; dlo reads "
                                 f"{', '.join(bags.ENCODINGS)}, and compressed jpeg, png and png compressedDepth")
            notes.append(f"{name} skipped (encoding {enc})")
            continue
        (given if name in given_images else found)[role].append(name)
    # a role no --topic fills is found by encoding, so that one topic given brings its partner
    roles = {r: given[r] or found[r] for r in given}
    rgb_topic = _only(bag, roles["rgb"], "colour image")
    depth_topic = _only(bag, roles["depth"], "depth image")
    main = rgb_topic or depth_topic
    if main is None:
        raise InputError(f"{bag.path}: no colour or depth image topic; its topics: {bag.listing()}")
    i, n, msg = _pick(bag, main, index)
    t_ns = bags.stamp_ns(msg.header)
    frame_id = bags.normalise_frame_id(msg.header.frame_id)
    rgb = depth = None
    first = _decode_image(main, msg, config)
    if main == rgb_topic:
        rgb = first
        if depth_topic is not None:
            dmsg, dt = _nearest(bag, depth_topic, t_ns)
            if dt * 1e-9 > config.sync_tolerance:
                raise InputError(f"no depth image on {depth_topic} within {config.sync_tolerance} s of the colour "
                                 f"image (nearest {dt * 1e-9:.3f} s away); raise sync_tolerance or give --topic")
            depth = _decode_image(depth_topic, dmsg, config)
            if bags.normalise_frame_id(dmsg.header.frame_id) != frame_id:
                notes.append(f"depth in frame {dmsg.header.frame_id!r} taken as registered to the colour image")
    else:
        depth = first
    if rgb is not None and depth is not None and depth.shape != rgb.shape[:2]:
        raise InputError(f"depth is {depth.shape[1]}x{depth.shape[0]} but the colour image is "
                         f"{rgb.shape[1]}x{rgb.shape[0]}: give a depth topic registered to the colour image")
    if depth is not None and not np.isfinite(depth).any():
        raise InputError(f"the depth image on {depth_topic or main} has no valid pixel")
    H, W = (rgb if rgb is not None else depth).shape[:2]

    infos = given_info or bag.of_type(bags.CAMERA_INFO)
    if len(infos) > 1:  # the camera info beside the image (.../color/image_raw, .../color/camera_info)
        infos = [x for x in infos if _namespace(x) == _namespace(main)] or infos
    info_topic = _only(bag, infos, "camera info")
    intr = None
    if info_topic is not None:
        imsg, _ = _nearest(bag, info_topic, t_ns)
        try:
            intr = bags.camera_info_to_intrinsics(imsg)
        except InputError as e:
            raise InputError(f"topic {info_topic}: {e}") from None
        if intr is None:
            notes.append(f"{info_topic} is uncalibrated (K = 0)")
        elif (intr.width, intr.height) != (W, H):
            raise InputError(f"camera info on {info_topic} is for {intr.width}x{intr.height}, the image is {W}x{H}")
    if intr is None:
        intr = Intrinsics.centred(W, H)
        notes.append("no camera info: principal point at the centre, a 60 deg field of view")
    elif any(intr.distortion):
        # the stages project with the pinhole model: the images are undistorted here, once
        coeffs = " ".join(f"{c:g}" for c in intr.distortion)
        rgb_u, depth_u, intr = undistort(rgb if rgb is not None else np.zeros((H, W, 3), np.uint8),
                                         depth if depth is not None else np.full((H, W), np.nan, np.float32), intr)
        rgb, depth = (rgb_u if rgb is not None else None), (depth_u if depth is not None else None)
        notes.append(f"undistorted (coefficients {coeffs}): the frame is a pinhole camera's")

    tf = bags.TfTree()
    tf_topics = bag.of_type(bags.TF)
    for name, _, m in bag.messages(tf_topics):
        tf.add(m, static=name.endswith("tf_static"))
    T = tf.lookup(config.world_frame, frame_id, t_ns) if tf_topics else None
    if T is None:
        T = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, config.camera_height], [0, 0, 0, 1.0]])
        why = (f"no tf from {config.world_frame!r} to {frame_id!r} (tf frames: {', '.join(tf.frames())})"
               if tf_topics else "no tf in the bag")
        notes.append(f"{why}: camera taken as looking straight down from {config.camera_height} m")
    if camera is None:
        camera = frame_id[: -len(bags.OPTICAL_SUFFIX)] if frame_id.endswith(bags.OPTICAL_SUFFIX) else frame_id
    frame = Frame(camera=camera or "bag", model="unknown", intrinsics=intr, T_world_camera=T.round(12).tolist(),
                  source="bag", stamp=t_ns / 1e9,
                  # no RGB: a uniform grey image, as frame import makes (colour tests pass, geometry decides)
                  rgb=rgb if rgb is not None else np.full((H, W, 3), 128, np.uint8),
                  depth=depth if depth is not None else np.full((H, W), np.nan, np.float32))
    # the workspace bag export writes beside the camera's images (<camera>/workspace)
    ws_topic = _namespace(_namespace(main)) + "/workspace"
    if ws_topic in bag.topics and bag.topics[ws_topic].msgtype == bags.STRING:
        # a String has no header: the message recorded nearest the image
        wmsg = min(bag.messages([ws_topic]), key=lambda rec: abs(rec[1] - t_ns))[2]
        try:
            ws = json.loads(wmsg.data)
            frame.workspace, frame.workspace_floor = ws["workspace"], ws.get("workspace_floor", [])
        except (ValueError, KeyError, TypeError):
            raise InputError(f"topic {ws_topic}: not the workspace JSON bag export writes") from None
    else:
        ws_topic = None
    if n > 1:
        notes.append(f"image {i} of {n} on {main}")
    used = [x for x in (rgb_topic, depth_topic, info_topic, ws_topic) if x is not None] + tf_topics
    return Imported(frame, "frame", used, notes)


def _series(bag: bags.BagReader, what: str, topics: list[str], index: int | None) -> Imported:
    msgtype = KINDS[what][0]
    if len(topics) > 1:
        raise InputError(f"--as {what} reads one topic; {len(topics)} given")
    topic = topics[0] if topics else _only(bag, bag.of_type(msgtype), msgtype)
    if topic is None:
        raise InputError(f"{bag.path}: no {msgtype} topic; its topics: {bag.listing()}")
    if index is None:
        msgs = [m for _, _, m in bag.messages([topic])]
    else:
        msgs = [_pick(bag, topic, index)[2]]
    if not msgs:
        raise InputError(f"{bag.path}: topic {topic} has no message")
    stamps = np.array([bags.stamp_ns(m.header) for m in msgs], np.int64)
    notes: list[str] = []
    if what == "joints":
        return Imported(_joints(msgs, stamps, topic), what, [topic], notes)
    frame_ids = sorted({bags.normalise_frame_id(m.header.frame_id) for m in msgs})
    if len(frame_ids) > 1:
        raise InputError(f"topic {topic} is in several frames ({', '.join(frame_ids)}); import one message "
                         f"at a time with --index")
    if what == "wrench":
        fw = [bags.wrench_to_arrays(m) for m in msgs]
        series = WrenchSeries(source="bag", frame_id=frame_ids[0], topic=topic, stamps_ns=stamps,
                              force=np.array([f for f, _ in fw]).reshape(-1, 3),
                              torque=np.array([w for _, w in fw]).reshape(-1, 3))
        return Imported(series, what, [topic], notes)
    decoded = []
    for k, m in enumerate(msgs):
        try:
            decoded.append(bags.pointcloud2_to_points(m))
        except InputError as e:
            raise InputError(f"topic {topic}, message {k}: {e}") from None
    counts = [len(p) for p, _ in decoded]
    dropped = np.array([d for _, d in decoded], np.int64)
    if dropped.any():
        notes.append(f"{int(dropped.sum())} points with NaN coordinates left out")
    series = ShapeSeries(source="bag", frame_id=frame_ids[0], topic=topic, stamps_ns=stamps,
                         offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
                         points=np.concatenate([p for p, _ in decoded]).reshape(-1, 3), dropped=dropped)
    return Imported(series, what, [topic], notes)


def _joints(msgs: list, stamps: np.ndarray, topic: str) -> JointSeries:
    """Columns: every joint named on the topic, in order of appearance; a message that leaves a
    joint out, or an array empty (ROS's "not measured"), gives NaN there."""
    names: list[str] = []
    for m in msgs:
        names += [n for n in m.name if n not in names]
    col = {n: j for j, n in enumerate(names)}
    out = {k: np.full((len(msgs), len(names)), np.nan) for k in ("position", "velocity", "effort")}
    for i, m in enumerate(msgs):
        for key in out:
            values = np.asarray(getattr(m, key), float)
            if values.size == 0:
                continue
            if values.size != len(m.name):
                raise InputError(f"topic {topic}, message {i}: {len(m.name)} joint names but {values.size} "
                                 f"{key} values")
            out[key][i, [col[n] for n in m.name]] = values
    return JointSeries(source="bag", names=names, topic=topic, stamps_ns=stamps, **out)
