"""ROS bags <-> dlo arrays, with `rosbags` (pure Python: reads and writes ROS1 ``.bag`` files and
ROS2 bag folders without a ROS install).

Reading: :class:`BagReader` opens a ROS1 bag, a ROS2 bag folder (or one of its ``.mcap`` /
``.db3`` files) and turns every failure of the file into an :class:`~dlo.errors.InputError`
naming the bag; the ``*_to_*`` functions decode single messages into the project's conventions
(RGB uint8, depth float32 metres with NaN = no data, intrinsics, N x 3 points); :class:`TfTree`
composes ``/tf`` and ``/tf_static`` into poses. Writing: :class:`BagWriter` writes a new bag
atomically (ROS1 when the path ends in ``.bag``, else a ROS2 folder) and builds the messages.

The camera frame of dlo (z along the optical axis, x right, y down in the image) is the ROS
optical frame (REP 103), so poses pass through unchanged. Stamps are int64 nanoseconds here:
a float64 second count holds an epoch time only to ~0.2 us.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import struct
import shutil
import tempfile
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dlo.errors import InputError
from dlo.geometry import Intrinsics

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"  # image_transport's compressed and compressedDepth
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
TF = "tf2_msgs/msg/TFMessage"
POSE = "geometry_msgs/msg/PoseStamped"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
STRING = "std_msgs/msg/String"

# A camera named X publishes in the frame X_optical_frame (the ROS naming of the z-forward frame).
OPTICAL_SUFFIX = "_optical_frame"

# Image encodings read here: name -> (role, numpy dtype, channels).
ENCODINGS = {
    "rgb8": ("rgb", "u1", 3), "bgr8": ("rgb", "u1", 3), "rgba8": ("rgb", "u1", 4), "bgra8": ("rgb", "u1", 4),
    "mono8": ("rgb", "u1", 1), "16UC1": ("depth", "u2", 1), "32FC1": ("depth", "f4", 1),
}
_POINTFIELD_FLOAT = {7: "f4", 8: "f8"}  # sensor_msgs/PointField FLOAT32, FLOAT64


def bag_sha256(path: str | os.PathLike) -> str:
    """sha256 of a bag: of the file for ROS1 (as frame import hashes its images); for a ROS2
    folder, of its files' names and contents in name order (metadata and storage together)."""
    p = Path(path)
    if p.is_file():
        return _file_sha(p)
    h = hashlib.sha256()
    for f in sorted(x for x in p.rglob("*") if x.is_file()):
        h.update(f"{f.relative_to(p).as_posix()}\0{_file_sha(f)}\n".encode())
    return h.hexdigest()


def _file_sha(p: Path) -> str:
    h = hashlib.sha256()
    with p.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) < 300 else text[:297] + "..."


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def normalise_frame_id(frame_id: str) -> str:
    """tf2 drops ROS1's leading slash: ``/world`` and ``world`` are one frame."""
    return frame_id.lstrip("/")


# --- reading ---------------------------------------------------------------------------------


@dataclasses.dataclass
class Topic:
    name: str
    msgtype: str
    count: int
    connections: list


class BagReader:
    """An open bag. Use as a context manager; every failure of the file is an InputError."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._reader = None
        self.topics: dict[str, Topic] = {}

    def __enter__(self) -> "BagReader":
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        p = self.path
        if not p.exists():
            raise InputError(f"{p}: no such bag")
        if p.is_file() and p.suffix not in (".bag", ".mcap", ".db3"):
            raise InputError(f"{p}: not a bag (a ROS1 .bag file, or a ROS2 bag folder or its .mcap/.db3 file)")
        if p.is_dir() and not (p / "metadata.yaml").exists():
            raise InputError(f"{p}: not a ROS2 bag folder (no metadata.yaml; a bare .mcap/.db3 file is read as given)")
        try:
            # Humble's rosbag2 stores no message definitions; later ones and every ROS1 bag do.
            reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except Exception as e:  # rosbags reports a damaged file with many exception types
            raise InputError(f"{p}: cannot read the bag ({_one_line(e)})") from None
        self._reader = reader
        try:
            for name, info in reader.topics.items():
                self.topics[name] = Topic(name, info.msgtype or "", info.msgcount, list(info.connections))
        except Exception as e:
            self.__exit__(None, None, None)
            raise InputError(f"{p}: cannot read the bag's topics ({_one_line(e)})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # closing a damaged bag must not hide the error being raised
                pass
            self._reader = None

    def listing(self) -> str:
        """The topics as one line: name (type, count)."""
        if not self.topics:
            return "none"
        return ", ".join(f"{t.name} ({t.msgtype.replace('/msg/', '/')}, {t.count})" for t in self.topics.values())

    def of_type(self, msgtype: str) -> list[str]:
        """The topics of a type that hold messages (a ROS2 bag lists topics that never got one)."""
        return [t.name for t in self.topics.values() if t.msgtype == msgtype and t.count > 0]

    def topic(self, name: str) -> Topic:
        if name not in self.topics:
            raise InputError(f"{self.path}: no topic {name!r}; its topics: {self.listing()}")
        return self.topics[name]

    def raw(self, names: list[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, serialized message) in log-time order, not decoded (cheap to skip)."""
        connections = [c for n in names for c in self.topic(n).connections]
        if not connections:
            return
        it = self._reader.messages(connections=connections)
        while True:
            try:
                connection, t, data = next(it)
            except StopIteration:
                return
            except Exception as e:
                raise InputError(f"{self.path}: cannot read the bag ({_one_line(e)})") from None
            yield connection.topic, t, data

    def decode(self, topic: str, data: bytes) -> Any:
        msgtype = self.topics[topic].msgtype
        try:
            return self._reader.deserialize(data, msgtype)
        except Exception as e:
            raise InputError(f"{self.path}: topic {topic}: cannot decode a {msgtype} message "
                             f"({_one_line(e)})") from None

    def messages(self, names: list[str]) -> Iterator[tuple[str, int, Any]]:
        for topic, t, data in self.raw(names):
            yield topic, t, self.decode(topic, data)

    def first(self, name: str) -> Any:
        for _, _, msg in self.messages([name]):
            return msg
        raise InputError(f"{self.path}: topic {name} has no message")


def image_role(encoding: str) -> str | None:
    """"rgb", "depth", or None for an encoding dlo does not read."""
    return ENCODINGS[encoding][0] if encoding in ENCODINGS else None


def compressed_role(fmt: str) -> str | None:
    """A CompressedImage's role from its format: image_transport writes "rgb8; jpeg compressed bgr8"
    (compressed) and "16UC1; compressedDepth png" (compressedDepth); some drivers just "jpeg"."""
    f = fmt.lower()
    if "compresseddepth" in f:
        return None if "rvl" in f else "depth"
    return "rgb" if any(k in f for k in ("jpeg", "jpg", "png")) else None


def message_image_role(msg: Any) -> tuple[str | None, str]:
    """(role, what it is encoded as) of an Image or CompressedImage message."""
    if hasattr(msg, "format"):
        return compressed_role(msg.format), msg.format
    return image_role(msg.encoding), msg.encoding


def _compressed_to_array(msg: Any, depth_unit: float) -> tuple[str, np.ndarray]:
    """A CompressedImage: colour as OpenCV decodes it (image_transport encodes bgr8 or mono8);
    compressedDepth as its codec writes it: a config header (the compression format, then the two
    float32 quantisation parameters), then a 16-bit PNG of 16UC1 depth in ``depth_unit``, or of
    32FC1 depth quantised as inverse depth (depth = a / (v - b), v = 0 no data)."""
    import cv2

    fmt = msg.format
    data = np.asarray(msg.data, np.uint8).reshape(-1).tobytes()
    role = compressed_role(fmt)
    if role is None:
        raise InputError(f"compressed image format {fmt!r} is not read here; dlo reads jpeg and png colour images "
                         "and png compressedDepth")
    if role == "rgb":
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"a {fmt!r} image that does not decode ({len(data)} bytes)")
        return "rgb", np.ascontiguousarray(img[..., ::-1])
    start = data.find(b"\x89PNG")
    if start not in (8, 12):  # the header: [format int32,] two float32 (older codecs wrote no format)
        raise InputError(f"a {fmt!r} image without the compressedDepth header and PNG data ({len(data)} bytes)")
    a, b = struct.unpack("<ff", data[start - 8:start])
    png = cv2.imdecode(np.frombuffer(data[start:], np.uint8), cv2.IMREAD_UNCHANGED)
    if png is None or png.ndim != 2 or png.dtype != np.uint16:
        raise InputError(f"a {fmt!r} image whose PNG does not decode to 16-bit depth")
    encoding = fmt.split(";")[0].strip()
    v = png.astype(np.float32)
    if encoding == "16UC1":
        depth = v * np.float32(depth_unit)
    elif encoding == "32FC1":
        with np.errstate(divide="ignore"):
            depth = (np.float32(a) / (v - np.float32(b))).astype(np.float32)
    else:
        raise InputError(f"compressedDepth of {encoding!r} is not read here; dlo reads 16UC1 and 32FC1")
    depth[png == 0] = np.nan
    return "depth", depth.astype(np.float32)


def image_to_array(msg: Any, depth_unit: float = 0.001) -> tuple[str, np.ndarray]:
    """A sensor_msgs/Image or CompressedImage -> ("rgb", H x W x 3 uint8) or ("depth", H x W float32 m,
    NaN = no data).

    mono8 becomes grey RGB; bgr8/rgba8/bgra8 are reordered, alpha dropped. 16UC1 depth is in units
    of ``depth_unit`` m (REP 118: mm); in both depth encodings 0 means no data (REP 118), so it
    becomes NaN, as dlo marks no data. Row padding (``step``) and big-endian data are honoured."""
    if hasattr(msg, "format"):
        return _compressed_to_array(msg, depth_unit)
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise InputError(f"image encoding {enc!r} is not read here; dlo reads {', '.join(ENCODINGS)}")
    role, dtype, channels = ENCODINGS[enc]
    H, W, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = W * channels * dt.itemsize
    data = np.asarray(msg.data, np.uint8).reshape(-1)
    if H == 0 or W == 0:
        raise InputError(f"empty {enc} image ({W}x{H})")
    if step < row or data.size < H * step:
        raise InputError(f"{enc} image {W}x{H}: {data.size} bytes with step {step}, expected {H} rows of "
                         f"at least {row} bytes")
    pixels = np.ascontiguousarray(data[: H * step].reshape(H, step)[:, :row]).view(dt).reshape(H, W, channels)
    if role == "depth":
        depth = pixels[..., 0].astype(np.float32)
        if enc == "16UC1":
            depth = (depth * np.float32(depth_unit)).astype(np.float32)
        depth[depth == 0] = np.nan
        return "depth", depth
    if channels == 1:
        rgb = np.repeat(pixels, 3, axis=2)
    else:
        rgb = pixels[..., :3]
        if enc.startswith("bgr"):
            rgb = rgb[..., ::-1]
    return "rgb", np.ascontiguousarray(rgb, dtype=np.uint8)


def _field(msg: Any, *names: str) -> Any:
    # ROS1 spells CameraInfo's matrices K D R P, ROS2 k d r p.
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise InputError(f"{getattr(msg, '__msgtype__', 'message')} has no field {names[0]!r}")


def camera_info_to_intrinsics(msg: Any) -> Intrinsics | None:
    """A sensor_msgs/CameraInfo -> Intrinsics; None for an uncalibrated camera (K all zero).

    plumb_bob and rational_polynomial coefficients are OpenCV's (k1 k2 p1 p2 k3 [k4 k5 k6]) and are
    kept as they are (at least five; bag import then undistorts the images); other distortion
    models mean something else and are refused."""
    K = np.asarray(_field(msg, "k", "K"), float).reshape(-1)
    D = [float(x) for x in np.asarray(_field(msg, "d", "D"), float).reshape(-1)]
    if K.size != 9 or not np.any(K):
        return None
    model = msg.distortion_model or "plumb_bob"
    if model not in ("plumb_bob", "rational_polynomial") and any(D):
        raise InputError(f"camera info: distortion model {model!r} is not the pinhole model dlo uses "
                         f"(plumb_bob, rational_polynomial)")
    D = D + [0.0] * (5 - len(D))
    return Intrinsics(int(msg.width), int(msg.height), float(K[0]), float(K[4]), float(K[2]), float(K[5]), D)


def pointcloud2_to_points(msg: Any) -> tuple[np.ndarray, int]:
    """A sensor_msgs/PointCloud2 -> (N x 3 float64 x y z in the order published, row by row, and
    how many points were dropped for a non-finite coordinate: NaN is no data).

    Reads x y z of type FLOAT32 or FLOAT64 at any offsets within any point_step, rows padded to
    row_step, either byte order; other fields are ignored."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise InputError(f"point cloud without field(s) {', '.join(missing)} (has {', '.join(fields) or 'none'})")
    H, W = int(msg.height), int(msg.width)
    ps, rs = int(msg.point_step), int(msg.row_step)
    order = ">" if msg.is_bigendian else "<"
    formats = []
    for n in "xyz":
        f = fields[n]
        if f.datatype not in _POINTFIELD_FLOAT or int(f.count) != 1:
            raise InputError(f"point cloud field {n!r}: datatype {f.datatype} count {f.count}; dlo reads "
                             f"FLOAT32 (7) or FLOAT64 (8), count 1")
        formats.append(order + _POINTFIELD_FLOAT[f.datatype])
        if int(f.offset) + np.dtype(formats[-1]).itemsize > ps:
            raise InputError(f"point cloud field {n!r} at offset {f.offset} lies outside point_step {ps}")
    data = np.asarray(msg.data, np.uint8).reshape(-1)
    if H * W == 0:
        return np.zeros((0, 3)), 0
    if rs < W * ps or data.size < H * rs:
        raise InputError(f"point cloud {W}x{H}: {data.size} bytes with point_step {ps}, row_step {rs}, "
                         f"expected {H} rows of at least {W * ps} bytes")
    dt = np.dtype({"names": list("xyz"), "formats": formats,
                   "offsets": [int(fields[n].offset) for n in "xyz"], "itemsize": ps})
    rows = np.ascontiguousarray(data[: H * rs].reshape(H, rs)[:, : W * ps])
    records = rows.view(dt).reshape(-1)
    points = np.column_stack([records[n].astype(np.float64) for n in "xyz"])
    finite = np.isfinite(points).all(axis=1)
    return points[finite], int((~finite).sum())


def wrench_to_arrays(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    w = msg.wrench
    return (np.array([w.force.x, w.force.y, w.force.z], float),
            np.array([w.torque.x, w.torque.y, w.torque.z], float))


def transform_to_matrix(t: Any) -> np.ndarray:
    """A geometry_msgs/Transform (or Pose) -> 4 x 4."""
    from dlo.geometry import quat_to_matrix

    p = t.translation if hasattr(t, "translation") else t.position
    q = t.rotation if hasattr(t, "rotation") else t.orientation
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(np.array([q.x, q.y, q.z, q.w], float))
    T[:3, 3] = [p.x, p.y, p.z]
    return T


class TfTree:
    """Transforms from /tf and /tf_static, composed along the tree in either direction.

    A dynamic edge is taken at its sample nearest in time to the lookup (not interpolated): the
    camera mounts of a cell are static, and a moving one is recorded at the camera's rate."""

    def __init__(self) -> None:
        self.static: dict[tuple[str, str], np.ndarray] = {}
        self.dynamic: dict[tuple[str, str], list[tuple[int, np.ndarray]]] = {}

    def add(self, msg: Any, static: bool) -> None:
        for ts in msg.transforms:
            edge = (normalise_frame_id(ts.header.frame_id), normalise_frame_id(ts.child_frame_id))
            T = transform_to_matrix(ts.transform)
            if static:
                self.static[edge] = T
            else:
                self.dynamic.setdefault(edge, []).append((stamp_ns(ts.header), T))

    def frames(self) -> list[str]:
        return sorted({f for e in list(self.static) + list(self.dynamic) for f in e})

    def _edge(self, edge: tuple[str, str], t_ns: int) -> np.ndarray:
        if edge in self.static:
            return self.static[edge]
        return min(self.dynamic[edge], key=lambda s: abs(s[0] - t_ns))[1]

    def lookup(self, target: str, source: str, t_ns: int) -> np.ndarray | None:
        """T_target_source (maps points of ``source`` into ``target``), or None without a path."""
        from dlo.geometry import invert

        target, source = normalise_frame_id(target), normalise_frame_id(source)
        if target == source:
            return np.eye(4)
        neighbours: dict[str, list[tuple[str, tuple[str, str], bool]]] = {}
        for parent, child in list(self.static) + list(self.dynamic):
            neighbours.setdefault(parent, []).append((child, (parent, child), True))
            neighbours.setdefault(child, []).append((parent, (parent, child), False))
        came: dict[str, tuple[str, tuple[str, str], bool] | None] = {target: None}
        queue = deque([target])
        while queue:
            f = queue.popleft()
            if f == source:
                break
            for g, edge, down in neighbours.get(f, []):
                if g not in came:
                    came[g] = (f, edge, down)
                    queue.append(g)
        if source not in came:
            return None
        T = np.eye(4)
        f = source
        while came[f] is not None:
            prev, edge, down = came[f]
            step = self._edge(edge, t_ns)
            T = (step if down else invert(step)) @ T
            f = prev
        return T


# --- writing ---------------------------------------------------------------------------------


class BagWriter:
    """A new bag, written atomically: ROS1 when ``path`` ends in ``.bag``, else a ROS2 bag folder
    (rosbag2 format 9, Jazzy and later; ``storage`` mcap or sqlite3).

    The bag is built under a temporary name beside ``path`` and renamed into place only when
    every message is written, so a failed export leaves nothing. An existing ``path`` is refused,
    as ROS's own recorders do: a bag folder is never deleted to make room."""

    def __init__(self, path: str | os.PathLike, storage: str = "mcap"):
        self.path = Path(path)
        self.ros1 = self.path.suffix == ".bag"
        if storage not in ("mcap", "sqlite3"):
            raise InputError(f"--storage {storage!r}: expected mcap or sqlite3")
        self.storage = storage
        self._writer = None
        self._tmp: Path | None = None
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> "BagWriter":
        from rosbags.typesys import Stores, get_typestore, get_types_from_msg

        if self.path.exists():
            raise InputError(f"{self.path} exists already; bags are not overwritten")
        if self.ros1:
            self.typestore = get_typestore(Stores.ROS1_NOETIC)
            # rosbags' Noetic store lacks tf2_msgs; this is its definition (md5 94810edda583a504dfda3829e70d7eec).
            self.typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
        else:
            self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.make = Messages(self.typestore, self.ros1)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent))
        inner = self._tmp / self.path.name
        try:
            if self.ros1:
                from rosbags.rosbag1 import Writer

                self._writer = Writer(inner)
            else:
                from rosbags.rosbag2 import StoragePlugin, Writer

                plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
                self._writer = Writer(inner, version=9, storage_plugin=plugin)
            self._writer.open()
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise
        return self

    def write(self, topic: str, msg: Any, t_ns: int, latched: bool = False) -> None:
        msgtype = msg.__msgtype__
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._add_connection(topic, msgtype, latched)
            self._connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise InputError(f"topic {topic}: {msgtype} after {conn.msgtype}; a topic has one type")
        data = (self.typestore.serialize_ros1(msg, msgtype) if self.ros1
                else self.typestore.serialize_cdr(msg, msgtype))
        self._writer.write(conn, int(t_ns), data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _add_connection(self, topic: str, msgtype: str, latched: bool):
        if self.ros1:
            return self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                               latching=1 if latched else None)
        qos = ()
        if latched:
            from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

            # what tf2's static broadcaster offers: a player then hands /tf_static to late subscribers
            zero = QosTime(0, 0)
            qos = (Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
                       QosLiveliness.AUTOMATIC, zero, False),)
        return self._writer.add_connection(topic, msgtype, typestore=self.typestore, offered_qos_profiles=qos)

    def __exit__(self, exc_type, exc, tb) -> None:
        writer, self._writer = self._writer, None
        try:
            if exc_type is None:
                writer.close()
                if self.path.exists():  # appeared while writing
                    raise InputError(f"{self.path} exists already; bags are not overwritten")
                os.rename(self._tmp / self.path.name, self.path)
            else:
                try:
                    writer.close()
                except Exception:  # the export's own error is the one to report
                    pass
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)


class Messages:
    """Builds messages of one typestore (ROS1 Noetic or ROS2), hiding their differences (ROS1's
    Header.seq, CameraInfo's K/k)."""

    def __init__(self, typestore: Any, ros1: bool):
        self.types = typestore.types
        self.ros1 = ros1

    def time(self, t_ns: int):
        if t_ns < 0:
            raise InputError(f"stamp {t_ns * 1e-9:.9f} s is before 1970; ROS times are not negative")
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        return self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def duration(self, seconds: float):
        sec, nsec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
        return self.types["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec)

    def header(self, t_ns: int, frame_id: str):
        H = self.types["std_msgs/msg/Header"]
        if self.ros1:
            return H(seq=0, stamp=self.time(t_ns), frame_id=frame_id)
        return H(stamp=self.time(t_ns), frame_id=frame_id)

    def image(self, t_ns: int, frame_id: str, array: np.ndarray):
        """H x W x 3 uint8 -> rgb8; H x W float -> 32FC1 metres, NaN kept (REP 118's no data)."""
        a = np.asarray(array)
        if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8:
            enc, data = "rgb8", np.ascontiguousarray(a)
        elif a.ndim == 2:
            enc, data = "32FC1", np.ascontiguousarray(a, dtype="<f4")
        else:
            raise InputError(f"no image encoding for an array of shape {a.shape} and type {a.dtype}")
        H, W = a.shape[:2]
        return self.types[IMAGE](header=self.header(t_ns, frame_id), height=H, width=W, encoding=enc,
                                 is_bigendian=0, step=data.nbytes // H,
                                 data=np.frombuffer(data.tobytes(), np.uint8))

    def camera_info(self, t_ns: int, frame_id: str, intr: Intrinsics):
        K = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], float)
        P = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], float)
        R = np.eye(3).reshape(-1)
        D = np.asarray(intr.distortion, float)
        model = "plumb_bob" if D.size <= 5 else "rational_polynomial"
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                             do_rectify=False)
        mats = {"K": K, "D": D, "R": R, "P": P} if self.ros1 else {"k": K, "d": D, "r": R, "p": P}
        return self.types[CAMERA_INFO](header=self.header(t_ns, frame_id), height=intr.height, width=intr.width,
                                       distortion_model=model, binning_x=0, binning_y=0, roi=roi, **mats)

    def pointcloud2(self, t_ns: int, frame_id: str, points: np.ndarray):
        """N x 3 -> an unordered cloud (height 1) of float32 x y z, in the points' order."""
        pts = np.ascontiguousarray(np.asarray(points, float).reshape(-1, 3), dtype="<f4")
        PF = self.types["sensor_msgs/msg/PointField"]
        fields = [PF(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
        return self.types[POINTCLOUD2](header=self.header(t_ns, frame_id), height=1, width=len(pts), fields=fields,
                                       is_bigendian=False, point_step=12, row_step=12 * len(pts),
                                       data=np.frombuffer(pts.tobytes(), np.uint8),
                                       is_dense=bool(np.isfinite(pts).all()))

    def _pose(self, T: np.ndarray):
        from dlo.geometry import matrix_to_quat

        T = np.asarray(T, float)
        q = matrix_to_quat(T[:3, :3])
        P = self.types["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3])
        Q = self.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])
        return P, Q

    def pose_stamped(self, t_ns: int, frame_id: str, T: np.ndarray):
        p, q = self._pose(T)
        pose = self.types["geometry_msgs/msg/Pose"](position=p, orientation=q)
        return self.types[POSE](header=self.header(t_ns, frame_id), pose=pose)

    def tf(self, transforms: list[tuple[int, str, str, np.ndarray]]):
        """[(stamp, parent, child, T_parent_child)] -> a tf2_msgs/TFMessage."""
        out = []
        for t_ns, parent, child, T in transforms:
            p, q = self._pose(T)
            V = self.types["geometry_msgs/msg/Vector3"](x=p.x, y=p.y, z=p.z)
            tr = self.types["geometry_msgs/msg/Transform"](translation=V, rotation=q)
            out.append(self.types["geometry_msgs/msg/TransformStamped"](header=self.header(t_ns, parent),
                                                                        child_frame_id=child, transform=tr))
        return self.types[TF](transforms=out)

    def joint_trajectory(self, t_ns: int, frame_id: str, names: list[str], waypoints: np.ndarray, times: np.ndarray):
        JP = self.types["trajectory_msgs/msg/JointTrajectoryPoint"]
        empty = np.zeros(0)
        points = [JP(positions=np.asarray(q, float), velocities=empty, accelerations=empty, effort=empty,
                     time_from_start=self.duration(float(t))) for q, t in zip(waypoints, times)]
        return self.types[TRAJECTORY](header=self.header(t_ns, frame_id), joint_names=list(names), points=points)

    def joint_state(self, t_ns: int, names: list[str], position, velocity, effort):
        """Each array as long as ``names`` or empty (ROS's "not measured")."""
        return self.types[JOINT_STATE](header=self.header(t_ns, ""), name=list(names),
                                       position=np.asarray(position, float), velocity=np.asarray(velocity, float),
                                       effort=np.asarray(effort, float))

    def wrench_stamped(self, t_ns: int, frame_id: str, force, torque):
        V = self.types["geometry_msgs/msg/Vector3"]
        w = self.types["geometry_msgs/msg/Wrench"](force=V(x=force[0], y=force[1], z=force[2]),
                                                   torque=V(x=torque[0], y=torque[1], z=torque[2]))
        return self.types[WRENCH](header=self.header(t_ns, frame_id), wrench=w)

    def string(self, text: str):
        return self.types[STRING](data=text)
