"""ROS bags: sim frames survive export + import bit for bit (ROS1, ROS2 mcap and sqlite3), the real
cdcpd bags import to shapes with the points and stamps rosbags reads from the raw messages, the
decoders follow the message layouts, and bad input is one line with exit 2 and nothing written."""

import dataclasses
import hashlib
import json
import struct
import types

import numpy as np
import pytest

from dlo import artifacts, bags
from dlo.errors import InputError
from dlo.geometry import Intrinsics
from dlo.schema import Frame, Grasp, GraspPose, HandoverPlan, JointSeries, ShapeSeries, World, WrenchSeries
from dlo.stages.bag_export import BagExportConfig, bag_export
from dlo.stages.bag_import import BagImportConfig, bag_import
from tests.conftest import ROOT, run_dlo

REAL_BAGS = ROOT.parent / "shared" / "datasets" / "ros-bags"


@pytest.fixture(scope="module")
def sim_frame(tmp_path_factory):
    """The inclined camera of the small bin, with calibration noise: a pose whose quaternion is no
    special case, depth with holes (NaN)."""
    from dlo.stages.capture import CaptureConfig, capture

    world = artifacts.load(World, ROOT / "fixtures" / "scenes" / "small" / "world.json")
    frame = capture(world, "inclined", CaptureConfig(extrinsic_trans_sigma=0.003, extrinsic_rot_sigma_deg=0.4)).frame
    assert np.isnan(frame.depth).any() and np.isfinite(frame.depth).any()
    path = tmp_path_factory.mktemp("frame") / "inclined"
    artifacts.save(frame, path, artifacts.Provenance(stage="test"))
    return frame, path.with_name("inclined.json")


def _assert_one_line_error(r, code, *needles):
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def _export(out, items, **cfg):
    with bags.BagWriter(out, cfg.pop("storage", "mcap")) as w:
        return bag_export(w, items, BagExportConfig(**cfg))


def _import(path, **kw):
    with bags.BagReader(path) as b:
        return bag_import(b, BagImportConfig(), **kw)


def _assert_same_frame(a: Frame, b: Frame):
    assert b.rgb.dtype == np.uint8 and b.rgb.tobytes() == a.rgb.tobytes()
    assert b.depth.dtype == np.float32 and np.array_equal(np.isnan(a.depth), np.isnan(b.depth))
    assert np.array_equal(a.depth, b.depth, equal_nan=True)
    assert b.intrinsics == a.intrinsics
    # through a quaternion and back: equal to 1e-12 (the 12 decimals capture rounds to)
    np.testing.assert_allclose(b.T_world_camera, a.T_world_camera, rtol=0, atol=1e-12)
    assert (b.camera, b.stamp, b.source) == (a.camera, a.stamp, "bag")
    assert (b.workspace, b.workspace_floor) == (a.workspace, a.workspace_floor)


@pytest.mark.parametrize("name,storage", [("f.bag", "mcap"), ("f_mcap", "mcap"), ("f_sqlite", "sqlite3")])
def test_sim_frame_round_trip(tmp_path, sim_frame, name, storage):
    frame, _ = sim_frame
    counts = _export(tmp_path / name, [("frame", frame)], storage=storage)
    assert frame.workspace and counts == {
        "/dlo/inclined/color/image_raw": 1, "/dlo/inclined/color/camera_info": 1, "/dlo/inclined/depth/image_raw": 1,
        "/dlo/inclined/depth/camera_info": 1, "/dlo/inclined/workspace": 1, "/tf_static": 1}
    r = _import(tmp_path / name)
    assert r.what == "frame" and not r.notes, r.notes
    _assert_same_frame(frame, r.artifact)
    if storage == "sqlite3":
        assert (tmp_path / name / f"{name}.db3").exists()


def test_frame_without_depth_round_trip(tmp_path):
    frame = artifacts.load(Frame, ROOT / "fixtures" / "scenes" / "small" / "top.json")
    frame.depth = np.full_like(frame.depth, np.nan)  # frame import's way of saying "no depth"
    counts = _export(tmp_path / "rgb_only", [("frame", frame)])
    assert "/dlo/top/depth/image_raw" not in counts
    r = _import(tmp_path / "rgb_only")
    assert r.artifact.rgb.tobytes() == frame.rgb.tobytes() and np.isnan(r.artifact.depth).all()


def test_frame_round_trip_through_the_cli(tmp_path, sim_frame):
    frame, path = sim_frame
    r = run_dlo("bag", "export", path, "--out", tmp_path / "x.bag")
    assert r.returncode == 0, r.stderr
    r = run_dlo("bag", "import", "--bag", tmp_path / "x.bag", "--out", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    saved = artifacts.load_with_provenance(Frame, tmp_path / "f.json")
    _assert_same_frame(frame, saved.artifact)
    assert saved.provenance.inputs == {"bag": hashlib.sha256((tmp_path / "x.bag").read_bytes()).hexdigest()}
    # the export's own provenance travels in the bag
    with bags.BagReader(tmp_path / "x.bag") as b:
        prov = json.loads(b.first("/dlo/provenance").data)
    assert prov["stage"] == "bag export" and prov["inputs"] == {str(path): artifacts.content_hash(path)}


def test_a_top_frame_through_a_bag_segments_and_grasps_as_the_original(tmp_path):
    """A bag round trip once lost the workspace, and segment then returned only the bin's rim and
    select-grasp put p_g on the bin wall, without a word."""
    from dlo.perception.grasp import SelectGraspConfig
    from dlo.perception.segmenter import SegmentConfig
    from dlo.stages.segment import segment_frame
    from dlo.stages.select_grasp import select_grasp

    frame = artifacts.load(Frame, ROOT / "fixtures" / "scenes" / "small" / "top.json")
    _export(tmp_path / "top.bag", [("frame", frame)])
    back = _import(tmp_path / "top.bag").artifact
    assert len(back.workspace) == 4 and len(back.workspace_floor) == 4
    a, b = segment_frame(frame, SegmentConfig()), segment_frame(back, SegmentConfig())
    assert len(a.masks) == len(b.masks) > 0 and np.array_equal(a.masks, b.masks)
    ga, gb = select_grasp(a, frame, SelectGraspConfig()), select_grasp(b, back, SelectGraspConfig())
    assert ga.chosen.mask == gb.chosen.mask
    assert np.linalg.norm(np.subtract(ga.chosen.position, gb.chosen.position)) < 1e-4


def test_a_frame_without_a_workspace_is_refused_by_segment_and_select_grasp(tmp_path):
    frame = artifacts.load(Frame, ROOT / "fixtures" / "scenes" / "small" / "top.json")
    bare = dataclasses.replace(frame, workspace=[], workspace_floor=[])
    artifacts.save(bare, tmp_path / "bare", artifacts.Provenance(stage="test"))
    r = run_dlo("segment", "--frame", tmp_path / "bare.json", "--out", tmp_path / "seg")
    _assert_one_line_error(r, 2, "has no workspace", "--workspace", "--world", "--no-workspace")
    assert not (tmp_path / "seg.json").exists()
    r = run_dlo("segment", "--frame", tmp_path / "bare.json", "--no-workspace", "--out", tmp_path / "seg")
    assert r.returncode == 0, r.stderr
    r = run_dlo("select-grasp", "--seg", tmp_path / "seg", "--frame", tmp_path / "bare.json", "--out", tmp_path / "g")
    _assert_one_line_error(r, 2, "has no workspace")
    assert not (tmp_path / "g.json").exists()


def test_a_workspace_given_on_import_by_polygon_or_by_world(tmp_path):
    from dlo.stages.frame_import import with_workspace

    frame = artifacts.load(Frame, ROOT / "fixtures" / "scenes" / "small" / "top.json")
    world = artifacts.load(World, ROOT / "fixtures" / "scenes" / "small" / "world.json")
    bare = dataclasses.replace(frame, workspace=[], workspace_floor=[])
    # the world's bin through the frame's (reported) pose: the workspace the capture gave
    projected = with_workspace(bare, world=world)
    assert projected.workspace == frame.workspace and projected.workspace_floor == frame.workspace_floor
    _export(tmp_path / "bare.bag", [("frame", bare)])
    r = run_dlo("bag", "import", "--bag", tmp_path / "bare.bag", "--world",
                ROOT / "fixtures" / "scenes" / "small" / "world.json", "--out", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    saved = artifacts.load_with_provenance(Frame, tmp_path / "f.json")
    assert saved.artifact.workspace == frame.workspace and "world" in saved.provenance.inputs
    r = run_dlo("bag", "import", "--bag", tmp_path / "bare.bag", "--workspace", "10,20 600,20 600,400",
                "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    p = artifacts.load(Frame, tmp_path / "p.json")
    assert p.workspace == [[10.0, 20.0], [600.0, 20.0], [600.0, 400.0]] and p.workspace_floor == []
    for bad, needle in (("10,20 600,20", "at least three vertices"), ("a,b c,d e,f", "at least three"),
                        ("-90,-90 -50,-90 -50,-50", "outside the")):
        r = run_dlo("bag", "import", "--bag", tmp_path / "bare.bag", "--workspace", bad, "--out", tmp_path / "q")
        _assert_one_line_error(r, 2, needle)
        assert not (tmp_path / "q.json").exists()


def test_frame_from_a_recording_of_other_drivers(tmp_path, sim_frame):
    """bgr8 colour, 16UC1 depth in mm (0 = no data), ROS1 spellings, the camera under a tf chain with a
    dynamic edge, a second camera's info in another namespace, and a second depth image far off in time."""
    frame, _ = sim_frame
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", bags.TF))
    m = bags.Messages(ts, ros1=True)
    t = 1_700_000_000_123_456_789
    H, W = frame.depth.shape
    mm = np.where(np.isnan(frame.depth), 0, np.round(frame.depth * 1000)).astype("<u2")
    depth = ts.types[bags.IMAGE](header=m.header(t + 3_000_000, "cam_optical_frame"), height=H, width=W,
                                 encoding="16UC1", is_bigendian=0, step=2 * W,
                                 data=np.frombuffer(mm.tobytes(), np.uint8))
    late = ts.types[bags.IMAGE](header=m.header(t + 900_000_000, "cam_optical_frame"), height=H, width=W,
                                encoding="16UC1", is_bigendian=0, step=2 * W, data=np.zeros(2 * W * H, np.uint8))
    bgr = ts.types[bags.IMAGE](header=m.header(t, "cam_optical_frame"), height=H, width=W, encoding="bgr8",
                               is_bigendian=0, step=3 * W,
                               data=np.frombuffer(frame.rgb[..., ::-1].tobytes(), np.uint8))
    intr = Intrinsics(W, H, 500.0, 501.0, 320.5, 240.25)  # distortion: test_a_distorted_camera_is_undistorted
    other = Intrinsics(W // 2, H // 2, 250.0, 250.0, 160.0, 120.0)
    T_world_base = np.array([[0, -1, 0, 0.5], [1, 0, 0, 0.1], [0, 0, 1, 0.8], [0, 0, 0, 1.0]])
    T_base_cam = np.asarray(frame.T_world_camera)
    with Writer(tmp_path / "rec.bag") as w:
        def put(topic, msg, stamp):
            c = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(c, stamp, ts.serialize_ros1(msg, msg.__msgtype__))
            return c

        put("/cam/color/image_raw", bgr, t)
        c = put("/cam/depth/image_rect_raw", depth, t + 3_000_000)
        w.write(c, t + 900_000_000, ts.serialize_ros1(late, bags.IMAGE))
        put("/cam/color/camera_info", m.camera_info(t, "cam_optical_frame", intr), t)
        put("/other/camera_info", m.camera_info(t, "other", other), t)
        put("/tf_static", m.tf([(0, "/world", "base", T_world_base)]), t)
        c = put("/tf", m.tf([(t - 10**9, "base", "cam_optical_frame", np.eye(4))]), t)
        w.write(c, t, ts.serialize_ros1(m.tf([(t, "base", "cam_optical_frame", T_base_cam)]), bags.TF))
    r = _import(tmp_path / "rec.bag")
    f = r.artifact
    assert f.rgb.tobytes() == frame.rgb.tobytes()
    assert np.array_equal(np.isnan(f.depth), np.isnan(frame.depth))
    np.testing.assert_array_equal(f.depth, np.where(mm == 0, np.nan, mm.astype(np.float32) * np.float32(0.001)))
    assert f.intrinsics == intr and f.camera == "cam" and f.stamp == t / 1e9
    np.testing.assert_allclose(f.T_world_camera, T_world_base @ T_base_cam, rtol=0, atol=1e-12)
    assert sorted(r.topics) == ["/cam/color/camera_info", "/cam/color/image_raw", "/cam/depth/image_rect_raw",
                                "/tf", "/tf_static"]  # not /other/camera_info: the info beside the image
    # without a path from the world frame: the documented assumption, and a note saying so
    with bags.BagReader(tmp_path / "rec.bag") as b:
        r = bag_import(b, BagImportConfig(world_frame="map", camera_height=0.7))
    assert np.array_equal(r.artifact.T_world_camera, [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.7], [0, 0, 0, 1]])
    assert any("no tf from 'map'" in n for n in r.notes)
    # the nearest depth image is 3 ms off: too far for a 1 ms tolerance
    with bags.BagReader(tmp_path / "rec.bag") as b, pytest.raises(InputError, match="no depth image .* within"):
        bag_import(b, BagImportConfig(sync_tolerance=0.001))


def test_a_distorted_camera_is_undistorted_on_import(tmp_path):
    """Dots on a plane 1 m away, drawn where a camera with barrel distortion sees them: after import
    they lie where the pinhole camera with the same K projects them, and the frame says it has no
    distortion (the stages project with the pinhole model; the distortion was once stored and never
    applied)."""
    import cv2
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    W, H = 640, 480
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    D = np.array([-0.25, 0.08, 0.001, -0.001, 0.0])
    grid = np.array([[x, y, 1.0] for x in np.linspace(-0.5, 0.5, 9) for y in np.linspace(-0.38, 0.38, 7)])
    seen, _ = cv2.projectPoints(grid, np.zeros(3), np.zeros(3), K, D)
    pinhole, _ = cv2.projectPoints(grid, np.zeros(3), np.zeros(3), K, np.zeros(5))
    img = np.zeros((H, W, 3), np.uint8)
    for u, v in seen.reshape(-1, 2):
        cv2.circle(img, (int(round(u * 16)), int(round(v * 16))), 3 * 16, (255, 255, 255), -1, cv2.LINE_AA, 4)
    depth = np.full((H, W), 1.0, np.float32)
    ts = get_typestore(Stores.ROS1_NOETIC)
    m = bags.Messages(ts, ros1=True)
    intr = Intrinsics(W, H, 500.0, 500.0, 319.5, 239.5, D.tolist())
    with Writer(tmp_path / "d.bag") as w:
        for topic, msg in (("/cam/color/image_raw", m.image(0, "cam_optical_frame", img)),
                           ("/cam/depth/image_raw", m.image(0, "cam_optical_frame", depth)),
                           ("/cam/color/camera_info", m.camera_info(0, "cam_optical_frame", intr))):
            c = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(c, 0, ts.serialize_ros1(msg, msg.__msgtype__))
    r = _import(tmp_path / "d.bag")
    f = r.artifact
    assert not any(f.intrinsics.distortion) and (f.intrinsics.fx, f.intrinsics.cx) == (500.0, 319.5)
    assert any("undistorted" in n for n in r.notes)
    grey = f.rgb[..., 0].astype(float)
    n, labels, stats, centres = cv2.connectedComponentsWithStats((grey > 60).astype(np.uint8))
    found = centres[1:][stats[1:, cv2.CC_STAT_AREA] > 10]
    assert len(found) == len(grid)
    for p in pinhole.reshape(-1, 2):
        assert np.min(np.linalg.norm(found - p, axis=1)) < 0.5  # px
    # depth by the nearest pixel: the plane stays exactly 1 m (barrel distortion: the distorted image
    # covers every undistorted pixel, so none comes from outside it)
    assert np.array_equal(f.depth, np.ones((H, W), np.float32))
    # the exported camera info then says what the data is: pinhole, no distortion
    _export(tmp_path / "again.bag", [("frame", f)])
    assert not any(_import(tmp_path / "again.bag").artifact.intrinsics.distortion)


def _compressed_depth(depth_m: np.ndarray, encoding: str, header_format: bool = True) -> bytes:
    """compressed_depth_image_transport's encoding, written out here: [format int32,] two float32
    quantisation parameters, then a 16-bit PNG (16UC1: mm; 32FC1: a / depth + b, 0 = no data)."""
    import cv2

    valid = np.isfinite(depth_m)
    if encoding == "16UC1":
        a, b = 0.0, 0.0
        v = np.where(valid, np.round(depth_m * 1000), 0).astype(np.uint16)
    else:
        quantisation, max_depth = 100.0, 10.0
        a = quantisation * (quantisation + 1.0)
        b = 1.0 - a / max_depth
        v = np.where(valid, np.round(a / np.where(valid, depth_m, 1.0) + b), 0).astype(np.uint16)
    ok, png = cv2.imencode(".png", v)
    assert ok
    return ((struct.pack("<i", 0) if header_format else b"") + struct.pack("<ff", a, b) + png.tobytes())


@pytest.mark.parametrize("colour,depth_encoding", [("png", "16UC1"), ("jpeg", "32FC1"), ("png", "16UC1-old")])
def test_compressed_colour_and_depth_topics(tmp_path, sim_frame, colour, depth_encoding):
    """What RealSense and rc_visard drivers record through image_transport: CompressedImage colour
    (jpeg or png, bgr8 inside) and compressedDepth (png 16UC1 in mm, or 32FC1 as quantised inverse
    depth; older codecs wrote no format word in the header), each beside its raw topic's name."""
    import cv2
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    frame, _ = sim_frame
    ts = get_typestore(Stores.ROS1_NOETIC)
    m = bags.Messages(ts, ros1=True)
    t = 1_700_000_000_000_000_000
    H, W = frame.depth.shape
    ok, encoded = cv2.imencode("." + colour, frame.rgb[..., ::-1])
    enc = depth_encoding.split("-")[0]
    fmt_colour = f"rgb8; {colour} compressed bgr8"
    cimg = ts.types[bags.COMPRESSED_IMAGE](header=m.header(t, "cam_optical_frame"), format=fmt_colour,
                                           data=np.frombuffer(encoded.tobytes(), np.uint8))
    payload = _compressed_depth(frame.depth, enc, header_format=not depth_encoding.endswith("old"))
    dimg = ts.types[bags.COMPRESSED_IMAGE](header=m.header(t, "cam_optical_frame"),
                                           format=f"{enc}; compressedDepth png", data=np.frombuffer(payload, np.uint8))
    intr = Intrinsics(W, H, 500.0, 501.0, 320.5, 240.25)
    with Writer(tmp_path / "rec.bag") as w:
        for topic, msg in (("/cam/color/image_raw/compressed", cimg),
                           ("/cam/depth/image_rect_raw/compressedDepth", dimg),
                           ("/cam/color/camera_info", m.camera_info(t, "cam_optical_frame", intr)),
                           ("/other/camera_info", m.camera_info(t, "other", intr))):
            c = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(c, t, ts.serialize_ros1(msg, msg.__msgtype__))
    r = _import(tmp_path / "rec.bag")
    f = r.artifact
    assert r.what == "frame" and f.intrinsics == intr
    if colour == "png":
        assert f.rgb.tobytes() == frame.rgb.tobytes()
    else:  # jpeg is lossy: close, and not reordered
        assert np.abs(f.rgb.astype(int) - frame.rgb).mean() < 4
    assert np.array_equal(np.isnan(f.depth), np.isnan(frame.depth))
    if enc == "16UC1":  # whole mm, exactly as the raw 16UC1 image reads
        mm = np.where(np.isnan(frame.depth), 0, np.round(frame.depth * 1000))
        np.testing.assert_array_equal(f.depth, np.where(mm == 0, np.nan, mm.astype(np.float32) * np.float32(0.001)))
    else:  # quantisation 100: steps of depth^2 / a, under 0.1 mm at 1 m
        err = np.abs(f.depth - frame.depth)[np.isfinite(frame.depth)]
        assert err.max() <= 1e-4 * np.nanmax(frame.depth) ** 2, err.max()


def test_a_compressed_format_not_read_is_one_line(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    m = bags.Messages(ts, ros1=True)
    msg = ts.types[bags.COMPRESSED_IMAGE](header=m.header(0, "cam"), format="16UC1; compressedDepth rvl",
                                          data=np.zeros(20, np.uint8))
    with Writer(tmp_path / "rvl.bag") as w:
        c = w.add_connection("/cam/depth/compressedDepth", msg.__msgtype__, typestore=ts)
        w.write(c, 0, ts.serialize_ros1(msg, msg.__msgtype__))
    r = run_dlo("bag", "import", "--bag", tmp_path / "rvl.bag", "--topic", "/cam/depth/compressedDepth",
                "--out", tmp_path / "f")
    _assert_one_line_error(r, 2, "compressedDepth rvl", "not read here")
    assert not (tmp_path / "f.json").exists()


def _real_bags():
    if not REAL_BAGS.is_dir():
        pytest.skip(f"{REAL_BAGS} is absent (the shared datasets live beside the project, not in it)")
    return sorted(REAL_BAGS.glob("*.bag"))


@pytest.mark.parametrize("name", ["cdcpd_rope10.bag", "cdcpd_rope11.bag"])
def test_real_cdcpd_bags_import_to_shapes(name):
    path = next((p for p in _real_bags() if p.name == name), None)
    if path is None:
        pytest.skip(f"{REAL_BAGS / name} is absent")
    # expected, straight from rosbags and the messages' own layout
    from rosbags.highlevel import AnyReader

    expected = []
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            assert conn.topic == "/cdcpd/tracker_points"
            msg = reader.deserialize(raw, conn.msgtype)
            assert [(f.name, f.offset, f.datatype) for f in msg.fields] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
            assert msg.point_step == 12 and not msg.is_bigendian and msg.row_step == 12 * msg.width
            xyz = np.frombuffer(bytes(msg.data), "<f4").reshape(-1, 3)
            expected.append((msg.width * msg.height, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                             msg.header.frame_id, xyz[np.isfinite(xyz).all(axis=1)]))
    r = _import(path)
    s = r.artifact
    assert r.what == "shapes" and isinstance(s, ShapeSeries) and s.topic == "/cdcpd/tracker_points"
    assert len(s.stamps_ns) == len(expected) == {"cdcpd_rope10.bag": 7, "cdcpd_rope11.bag": 3}[name]
    counts = np.diff(s.offsets)
    assert (counts + s.dropped).tolist() == [n for n, *_ in expected]
    assert s.stamps_ns.tolist() == [t for _, t, *_ in expected]
    assert {s.frame_id} == {f for *_, f, _ in expected}
    for i, (*_, xyz) in enumerate(expected):
        assert np.array_equal(s.shape(i), xyz.astype(np.float64))


def test_real_bag_through_the_cli_with_provenance(tmp_path):
    path = next((p for p in _real_bags() if p.name == "cdcpd_rope11.bag"), None)
    if path is None:
        pytest.skip("cdcpd_rope11.bag is absent")
    r = run_dlo("bag", "import", "--bag", path, "--out", tmp_path / "rope")
    assert r.returncode == 0, r.stderr
    assert "3 shapes of 11 points" in r.stderr
    saved = artifacts.load_with_provenance(ShapeSeries, tmp_path / "rope.json")
    assert saved.provenance.inputs == {"bag": hashlib.sha256(path.read_bytes()).hexdigest()}
    assert saved.provenance.stage == "bag import" and saved.provenance.config["as"] == "shapes"
    # and back out (ROS2) and in again, unchanged: the points came as float32
    r = run_dlo("bag", "export", tmp_path / "rope.json", "--out", tmp_path / "rope2")
    assert r.returncode == 0, r.stderr
    again = _import(tmp_path / "rope2", topics=["/dlo/shape"]).artifact
    for key in ("stamps_ns", "offsets", "points", "dropped"):
        assert np.array_equal(getattr(again, key), getattr(saved.artifact, key)), key
    assert again.frame_id == saved.artifact.frame_id


def _cloud(points, fields, point_step, row_pad=0, height=1, big=False):
    """A PointCloud2-like message: ``fields`` [(name, offset, numpy type)], rows padded by ``row_pad``."""
    n = len(points) // height
    dt = np.dtype({"names": [f[0] for f in fields], "formats": [(">" if big else "<") + f[2] for f in fields],
                   "offsets": [f[1] for f in fields], "itemsize": point_step})
    rec = np.zeros(len(points), dt)
    for k, name in enumerate("xyz"):
        if name in dt.names:
            rec[name] = points[:, k]
    rows = rec.tobytes()
    data = b"".join(rows[r * n * point_step:(r + 1) * n * point_step] + b"\xee" * row_pad for r in range(height))
    code = {"f4": 7, "f8": 8, "u4": 6}
    return types.SimpleNamespace(
        height=height, width=n, point_step=point_step, row_step=n * point_step + row_pad, is_bigendian=big,
        fields=[types.SimpleNamespace(name=f[0], offset=f[1], datatype=code[f[2]], count=1) for f in fields],
        data=np.frombuffer(data, np.uint8))


def test_pointcloud2_layouts():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(12, 3)).astype(np.float32).astype(float)
    pts[[3, 7]] = np.nan
    # rgb first, z before y, padding in each point and each row, two rows, big-endian
    msg = _cloud(pts, [("rgb", 0, "u4"), ("x", 4, "f4"), ("z", 8, "f4"), ("y", 16, "f4")], 24, row_pad=5,
                 height=2, big=True)
    got, dropped = bags.pointcloud2_to_points(msg)
    assert dropped == 2 and np.array_equal(got, pts[np.isfinite(pts).all(axis=1)])
    got, dropped = bags.pointcloud2_to_points(_cloud(pts, [("x", 0, "f8"), ("y", 8, "f8"), ("z", 16, "f8")], 32))
    assert dropped == 2 and got.shape == (10, 3)
    with pytest.raises(InputError, match="without field"):
        bags.pointcloud2_to_points(_cloud(pts, [("x", 0, "f4"), ("y", 4, "f4"), ("q", 8, "f4")], 12))
    short = _cloud(pts, [("x", 0, "f4"), ("y", 4, "f4"), ("z", 8, "f4")], 12)
    short.data = short.data[:-1]
    with pytest.raises(InputError, match="bytes"):
        bags.pointcloud2_to_points(short)


def _image(array, encoding, big=False, pad=0):
    a = np.ascontiguousarray(array)
    if a.dtype.itemsize > 1:
        a = a.astype(a.dtype.newbyteorder(">" if big else "<"))
    H, W = a.shape[:2]
    row = a.nbytes // H
    data = b"".join(a.tobytes()[r * row:(r + 1) * row] + b"\0" * pad for r in range(H))
    return types.SimpleNamespace(height=H, width=W, encoding=encoding, is_bigendian=big, step=row + pad,
                                 data=np.frombuffer(data, np.uint8))


def test_image_encodings():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    assert np.array_equal(bags.image_to_array(_image(rgb, "rgb8", pad=3))[1], rgb)
    assert np.array_equal(bags.image_to_array(_image(rgb[..., ::-1], "bgr8"))[1], rgb)
    bgra = np.concatenate([rgb[..., ::-1], np.full((4, 5, 1), 9, np.uint8)], axis=2)
    assert np.array_equal(bags.image_to_array(_image(bgra, "bgra8"))[1], rgb)
    mono = rgb[..., 0]
    role, grey = bags.image_to_array(_image(mono, "mono8"))
    assert role == "rgb" and np.array_equal(grey, np.stack([mono] * 3, axis=2))
    mm = np.array([[0, 1000, 1234], [65535, 0, 2]], np.uint16)
    for big in (False, True):
        role, d = bags.image_to_array(_image(mm, "16UC1", big=big, pad=2))
        assert role == "depth" and d.dtype == np.float32
        np.testing.assert_array_equal(d, np.where(mm == 0, np.nan, mm * np.float32(0.001)).astype(np.float32))
    m = np.array([[0.0, 1.5], [np.nan, 0.25]], np.float32)
    _, d = bags.image_to_array(_image(m, "32FC1", big=True))
    np.testing.assert_array_equal(d, [[np.nan, 1.5], [np.nan, 0.25]])
    with pytest.raises(InputError, match="yuv422"):
        bags.image_to_array(_image(rgb[..., :2], "yuv422"))


def test_series_and_stage_outputs_round_trip(tmp_path):
    t = 1_600_000_000_000_000_000 + np.arange(4, dtype=np.int64) * 1_000_001
    wrench = WrenchSeries(source="real", frame_id="ft_sensor", stamps_ns=t,
                          force=np.arange(12.0).reshape(4, 3), torque=-np.arange(12.0).reshape(4, 3) / 7)
    joints = JointSeries(source="real", names=["a", "b", "c"], stamps_ns=t[:2],
                         position=np.array([[0.1, 0.2, 0.3], [0.4, np.nan, 0.6]]),
                         velocity=np.array([[1.0, 2.0, 3.0], [np.nan, np.nan, np.nan]]),
                         effort=np.full((2, 3), np.nan))
    T = np.array([[0, 1, 0, 0.4], [1, 0, 0, -0.2], [0, 0, -1, 0.15], [0, 0, 0, 1.0]])
    grasp = Grasp(frame_hash=None, segmentation_hash=None, chosen=GraspPose(0, 0.5, [0.4, -0.2, 0.15], 0.3),
                  T_world_grasp=T.tolist(), jaw_opening=0.03, length=0.5, shape=np.linspace([0, 0, 0], [0.5, 0, 0], 9))
    plan = HandoverPlan(robot="panda", shape_hash=None, world_hash=None, l_g=0.1, grasp_index=3,
                        T_world_grasp=T.tolist(), T_world_pregrasp=T.tolist(), chosen=0, cost=1.0, planner="RRTConnect",
                        planning_s=0.1, waypoints=np.linspace(np.zeros(7), np.ones(7), 5), times=np.linspace(0, 2, 5))
    for name in ("s.bag", "s2"):
        counts = _export(tmp_path / name, [("w", wrench), ("j", joints), ("g", grasp), ("p", plan)], stamp=12.5)
        assert counts["/dlo/wrench"] == 4 and counts["/dlo/joint_states"] == 2
        w2 = _import(tmp_path / name, what="wrench").artifact
        assert w2.frame_id == "ft_sensor" and np.array_equal(w2.stamps_ns, t)
        assert np.array_equal(w2.force, wrench.force) and np.array_equal(w2.torque, wrench.torque)
        j2 = _import(tmp_path / name, topics=["/dlo/joint_states"]).artifact
        assert j2.names == ["a", "b", "c"]
        for key in ("position", "velocity", "effort"):
            # the second message lacks joint b and all velocities: NaN in, NaN out
            assert np.array_equal(getattr(j2, key), getattr(joints, key), equal_nan=True), key
        with bags.BagReader(tmp_path / name) as b:
            pose = b.first("/dlo/grasp/pose")
            traj = b.first("/dlo/panda/handover/trajectory")
            assert b.topics["/dlo/grasp/shape"].msgtype == bags.POINTCLOUD2
        assert bags.stamp_ns(pose.header) == 12_500_000_000 and pose.header.frame_id == "world"
        np.testing.assert_allclose(bags.transform_to_matrix(pose.pose), T, atol=1e-12)
        assert traj.joint_names == [f"panda_joint{i}" for i in range(1, 8)] and len(traj.points) == 5
        np.testing.assert_array_equal(traj.points[-1].positions, np.ones(7))
        assert traj.points[-1].time_from_start.sec == 2 and traj.points[2].time_from_start.nanosec == 0


def test_a_failed_export_leaves_nothing(tmp_path, sim_frame):
    frame, _ = sim_frame
    plan = HandoverPlan(robot="ur", shape_hash=None, world_hash=None, l_g=0.1, grasp_index=0,
                        T_world_grasp=np.eye(4).tolist(), T_world_pregrasp=np.eye(4).tolist(), chosen=0, cost=0.0,
                        planner="x", planning_s=0.0,
                        waypoints=np.zeros((3, 6)), times=np.arange(3.0))
    for name in ("x.bag", "x"):
        with pytest.raises(InputError, match="6-joint trajectory"):
            _export(tmp_path / name, [("frame", frame), ("plan", plan)])
        assert list(tmp_path.iterdir()) == []


def test_tf_tree_composes_both_ways():
    tf = bags.TfTree()
    a = np.array([[0, -1, 0, 1.0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    b = np.array([[1, 0, 0, 0], [0, 0, -1, 2.0], [0, 1, 0, 0], [0, 0, 0, 1]])
    msg = types.SimpleNamespace(transforms=[
        types.SimpleNamespace(header=types.SimpleNamespace(frame_id=p, stamp=types.SimpleNamespace(sec=0, nanosec=0)),
                              child_frame_id=c, transform=types.SimpleNamespace(
                                  translation=types.SimpleNamespace(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                                  rotation=types.SimpleNamespace(**dict(zip("xyzw", _quat(T))))))
        for p, c, T in (("world", "base", a), ("base", "cam", b))])
    tf.add(msg, static=True)
    np.testing.assert_allclose(tf.lookup("world", "cam", 0), a @ b, atol=1e-12)
    np.testing.assert_allclose(tf.lookup("cam", "world", 0), np.linalg.inv(a @ b), atol=1e-12)
    assert tf.lookup("world", "elsewhere", 0) is None


def _quat(T):
    from dlo.geometry import matrix_to_quat

    return matrix_to_quat(T[:3, :3])


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory, sim_frame):
    frame, _ = sim_frame
    out = tmp_path_factory.mktemp("bags") / "small.bag"
    shapes = ShapeSeries(source="sim", frame_id="world", stamps_ns=np.array([5], np.int64),
                         offsets=np.array([0, 3], np.int64), points=np.eye(3), dropped=np.zeros(1, np.int64))
    _export(out, [("f", frame), ("s", shapes)])
    return out


def test_cli_missing_bag(tmp_path):
    r = run_dlo("bag", "import", "--bag", tmp_path / "none.bag", "--out", tmp_path / "x")
    _assert_one_line_error(r, 2, "none.bag", "no such bag")
    assert list(tmp_path.iterdir()) == []


def test_cli_corrupt_bag(tmp_path, small_bag):
    bad = tmp_path / "bad.bag"
    bad.write_bytes(small_bag.read_bytes()[:5000])
    r = run_dlo("bag", "import", "--bag", bad, "--out", tmp_path / "x")
    _assert_one_line_error(r, 2, "bad.bag", "cannot read the bag")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.bag"]


def test_cli_unknown_topic_and_wrong_type(tmp_path, small_bag):
    r = run_dlo("bag", "import", "--bag", small_bag, "--topic", "/nope", "--out", tmp_path / "x")
    _assert_one_line_error(r, 2, "no topic '/nope'", "/dlo/shape (sensor_msgs/PointCloud2, 1)")
    r = run_dlo("bag", "import", "--bag", small_bag, "--as", "shapes", "--topic", "/dlo/inclined/color/image_raw",
                "--out", tmp_path / "x")
    _assert_one_line_error(r, 2, "/dlo/inclined/color/image_raw is sensor_msgs/msg/Image",
                           "--as shapes reads sensor_msgs/msg/PointCloud2")
    # a bag with frames and shapes: which one is asked for
    r = run_dlo("bag", "import", "--bag", small_bag, "--out", tmp_path / "x")
    _assert_one_line_error(r, 2, "frame (", "shapes (/dlo/shape)", "--as")
    assert list(tmp_path.iterdir()) == []


def test_cli_export_refuses_what_it_cannot_write(tmp_path, small_bag):
    truth = ROOT / "fixtures" / "scenes" / "small" / "top.truth.json"
    r = run_dlo("bag", "export", truth, "--out", tmp_path / "w.bag")
    _assert_one_line_error(r, 2, "top.truth.json", "dlo.frame_truth artifact has no ROS message")
    before = small_bag.read_bytes()
    r = run_dlo("bag", "export", ROOT / "fixtures" / "scenes" / "small" / "top.json", "--out", small_bag)
    _assert_one_line_error(r, 2, "exists already")
    assert small_bag.read_bytes() == before
    assert list(tmp_path.iterdir()) == []
    assert sorted(p.name for p in small_bag.parent.iterdir()) == ["small.bag"]  # no temporary left behind


def test_a_world_exports_its_robots_and_cables_for_ros_tools(tmp_path):
    """Exported bags opened in Foxglove with no robot in them: a world now brings each robot's
    description, joint states and every link's pose on /tf_static, and the cables."""
    import xml.etree.ElementTree as ET

    from dlo.model.cable import world_centrelines
    from dlo.model.kinematics import Arm

    world = artifacts.load(World, ROOT / "fixtures" / "scenes" / "fullrun" / "world.json")
    counts = _export(tmp_path / "w.bag", [("world", world)])
    names = [r.name for r in world.robots]
    for n in names:
        assert counts[f"/dlo/{n}/robot_description"] == 1 and counts[f"/dlo/{n}/joint_states"] == 1
    assert counts["/dlo/cables"] == 1 and counts["/tf_static"] == 1
    with bags.BagReader(tmp_path / "w.bag") as b:
        urdf = ET.fromstring(b.first("/dlo/ur10e/robot_description").data)
        links = {link.get("name") for link in urdf.iter("link")}
        tf = b.first("/tf_static")
        cables = bags.pointcloud2_to_points(b.first("/dlo/cables"))[0]
        joints = b.first("/dlo/panda_a/joint_states")
    assert links and all(link.startswith("ur10e/") for link in links)
    assert all(m.get("filename", "").startswith("package://example-robot-data/")
               for m in urdf.iter("mesh") if m.get("filename", "").endswith((".stl", ".dae")))
    published = {t.child_frame_id: t for t in tf.transforms}
    assert links <= set(published)  # every link of the description has its pose
    # the TCP's pose in the bag is the arm model's at the world's joint angles
    spec = world.robot("ur10e")
    T = Arm.for_robot(spec).fk(world.robot_q.get("ur10e", spec.home))
    p = published["ur10e/tcp"].transform.translation
    np.testing.assert_allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-9)
    assert len(joints.name) == 7 and joints.name[0].startswith("panda_a/")
    assert len(cables) == sum(len(c) for c in world_centrelines(world))
