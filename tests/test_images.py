"""Images come in upright: a photo's EXIF orientation is applied wherever a file is read."""

import cv2
import numpy as np
import pytest
from PIL import Image, ImageOps

from dlo import artifacts
from dlo.images import exif_orientation, read_grey, read_image, read_rgb
from dlo.schema import Frame, Segmentation
from tests.conftest import run_dlo

H, W = 240, 320  # the scene as shown: landscape


def _scene():
    """A dark background with one light cable (RGB, as shown) and the cable's own mask."""
    img = np.full((H, W, 3), 25, np.uint8)
    x = np.linspace(20, 300, 60)
    line = np.column_stack([x, 70 + 30 * np.sin(x / 50) + 0.3 * (x - 20)]).astype(np.int32)
    cv2.polylines(img, [line], False, (230, 200, 60), 9)
    return img, np.all(img == (230, 200, 60), axis=2)


def _save(path, stored: np.ndarray, orientation: int, **kw):
    im = Image.fromarray(stored)
    exif = im.getexif()
    exif[0x0112] = orientation
    im.save(path, exif=exif.tobytes(), **kw)


def _sideways_photo(tmp_path):
    """The scene as a camera held a quarter turn anticlockwise stores it: portrait pixels and
    orientation 6 (turn a quarter clockwise to show)."""
    upright, cable = _scene()
    _save(tmp_path / "photo.jpg", np.rot90(upright, 1), 6, quality=95)
    return upright, cable


@pytest.mark.parametrize("ext", ["png", "jpg"])
def test_every_orientation_is_turned_as_pillow_turns_it(tmp_path, ext):
    rgb = np.random.default_rng(0).integers(0, 256, (6, 10, 3), dtype=np.uint8)
    for o in range(1, 9):
        path = tmp_path / f"o{o}.{ext}"
        _save(path, rgb, o, **({"quality": 100} if ext == "jpg" else {}))
        assert exif_orientation(path) == o
        shown = np.asarray(ImageOps.exif_transpose(Image.open(path)).convert("RGB"))
        got = read_rgb(path)
        assert got.shape == shown.shape == ((6, 10, 3) if o < 5 else (10, 6, 3))
        if ext == "png":  # lossless: the same pixels
            assert np.array_equal(got, shown)
        assert read_grey(path).shape == shown.shape[:2]
        # OpenCV's own flags agree with IMREAD_UNCHANGED once the tag is applied
        assert read_image(path, cv2.IMREAD_COLOR).shape == read_image(path).shape


def test_an_untagged_image_and_16_bit_depth_read_as_stored(tmp_path):
    depth = np.arange(12, dtype=np.uint16).reshape(3, 4) * 5000
    cv2.imwrite(str(tmp_path / "d.png"), depth)
    assert exif_orientation(tmp_path / "d.png") == 1
    got = read_image(tmp_path / "d.png")
    assert got.dtype == np.uint16 and np.array_equal(got, depth)
    (tmp_path / "x.png").write_bytes(b"not an image")
    assert exif_orientation(tmp_path / "x.png") == 1


def test_segment_reads_a_sideways_photo_upright(tmp_path):
    upright, cable = _sideways_photo(tmp_path)
    r = run_dlo("segment", "--rgb", tmp_path / "photo.jpg", "--out", tmp_path / "seg")
    assert r.returncode == 0, r.stderr
    s = artifacts.load(Segmentation, tmp_path / "seg")
    assert (s.width, s.height) == (W, H) and s.masks.shape[1:] == (H, W)
    best = max(((m & cable).sum() / (m | cable).sum() for m in s.masks), default=0)
    assert best > 0.6


def test_a_mask_of_the_stored_pixels_is_refused_naming_both_sizes(tmp_path):
    _, cable = _sideways_photo(tmp_path)
    cv2.imwrite(str(tmp_path / "mask.png"), np.rot90(cable, 1).astype(np.uint8) * 255)  # drawn unturned
    r = run_dlo("segment", "--rgb", tmp_path / "photo.jpg", "--foreground", f"mask:{tmp_path / 'mask.png'}",
                "--out", tmp_path / "seg")
    assert r.returncode == 2, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"is {H}x{W}" in lines[0] and f"{W}x{H} (stored {H}x{W}, EXIF orientation 6" in lines[0], lines[0]
    assert not list(tmp_path.glob("seg*"))
    # the same mask turned upright is accepted
    cv2.imwrite(str(tmp_path / "mask.png"), cable.astype(np.uint8) * 255)
    r = run_dlo("segment", "--rgb", tmp_path / "photo.jpg", "--foreground", f"mask:{tmp_path / 'mask.png'}",
                "--out", tmp_path / "seg")
    assert r.returncode == 0, r.stderr


def test_frame_import_reads_a_sideways_photo_and_depth_upright(tmp_path):
    upright, _ = _sideways_photo(tmp_path)
    heights = np.zeros((H, W), np.uint16)
    heights[:, : W // 2] = 100  # the left half raised: tells a turn from a mirror
    heights[: H // 2] += 7
    _save(tmp_path / "depth.png", np.rot90(heights, -1).copy(), 8)  # stored a quarter turn the other way
    r = run_dlo("frame", "import", "--rgb", tmp_path / "photo.jpg", "--depth", tmp_path / "depth.png",
                "--depth-scale", "0.001", "--out", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    f = artifacts.load(Frame, tmp_path / "f")
    assert f.rgb.shape == (H, W, 3) and (f.intrinsics.width, f.intrinsics.height) == (W, H)
    assert np.abs(f.rgb.astype(int) - upright).mean() < 3  # JPEG's loss only
    assert np.allclose(f.depth[10, 10], 0.107) and np.allclose(f.depth[-10, -10], np.nan, equal_nan=True)
    assert np.allclose(f.depth[-10, 10], 0.100) and np.allclose(f.depth[10, -10], 0.007)


def test_the_dataset_reader_reads_a_sideways_photo_upright(tmp_path):
    from dlo.experiments.segmentation import dataset_scenes

    upright, cable = _sideways_photo(tmp_path)
    (tmp_path / "photo.jpg").rename(tmp_path / "00000.jpg")
    cv2.imwrite(str(tmp_path / "00000_mask_0.png"), cable.astype(np.uint8) * 255)
    [(path, rgb, truth)] = list(dataset_scenes(tmp_path, None))
    assert rgb.shape == (H, W, 3) and truth.shape == (1, H, W) and np.array_equal(truth[0], cable)
    assert np.abs(rgb.astype(int) - upright).mean() < 3
