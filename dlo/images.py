"""Image files as arrays, upright: every image that comes in from a file is read here.

A camera that is held sideways stores its pixels as the sensor read them and says in the EXIF
orientation tag how to turn them for display; every viewer applies it, so a user's photo and the
mask drawn over it in an editor are both upright. OpenCV applies the tag for some flags and
versions and not others (5.1: ``IMREAD_COLOR`` and ``IMREAD_GRAYSCALE`` do, ``IMREAD_UNCHANGED``,
the only flag that keeps 16-bit depth and colour as stored, does not). So OpenCV decodes with
the tag ignored, and the tag, read with Pillow, is applied here: the same result for every flag,
format and OpenCV version, and the decoded pixels of an untagged image stay what they were.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from dlo.errors import InputError

ORIENTATION_TAG = 0x0112  # EXIF/TIFF "Orientation", 1..8

# What each orientation asks of the stored pixels to show them upright (EXIF 2.3, 4.6.4 A):
# 2 mirrored, 3 upside down, 4 mirrored upside down, 5 transposed, 6 turned a quarter
# clockwise, 7 transposed the other way, 8 a quarter anticlockwise.
_UPRIGHT = {
    1: lambda a: a,
    2: lambda a: a[:, ::-1],
    3: lambda a: a[::-1, ::-1],
    4: lambda a: a[::-1],
    5: lambda a: a.swapaxes(0, 1),
    6: lambda a: np.rot90(a, -1),
    7: lambda a: np.rot90(a, 2).swapaxes(0, 1),
    8: lambda a: np.rot90(a, 1),
}


def exif_orientation(path: Path | str) -> int:
    """The image's EXIF orientation (1..8; 1, upright as stored, where it has none or an
    unknown value, or where Pillow cannot open the file)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            if im.format == "PNG":
                # Pillow decodes a whole PNG to find an eXIf chunk after the pixels: scan instead
                blob = _png_exif(path)
                exif = Image.Exif()
                if blob:
                    exif.load(blob)
            else:
                exif = im.getexif()
            value = exif.get(ORIENTATION_TAG, 1)
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError, struct.error):
        return 1
    return int(value) if value in _UPRIGHT else 1


def upright(array: np.ndarray, orientation: int) -> np.ndarray:
    """``array`` (H x W or H x W x C, as stored) turned as ``orientation`` asks (contiguous)."""
    return np.ascontiguousarray(_UPRIGHT.get(orientation, _UPRIGHT[1])(array))


# Larger images are refused before they are decoded (a stage's memory grows with the pixels:
# segment on 10000 x 10000 passed 6 GB); a stage's config can raise it (segment: max_pixels).
MAX_PIXELS = 40_000_000


def check_file(path: Path | str, max_pixels: int = MAX_PIXELS) -> None:
    """Refuse an image file that is truncated or larger than ``max_pixels``, before decoding it:
    OpenCV decodes a truncated JPEG partly (grey below the cut, and libjpeg's warning on stderr)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            fmt, (W, H) = im.format, im.size
        size = path.stat().st_size
        with open(path, "rb") as f:
            f.seek(max(0, size - 4096))
            tail = f.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such image") from None
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as e:
        raise InputError(f"{path}: cannot read the image ({e})") from None
    if W * H > max_pixels:
        raise InputError(f"{path}: {W}x{H} is larger than {max_pixels} px (raise max_pixels to read it)")
    if (fmt == "JPEG" and b"\xff\xd9" not in tail) or (fmt == "PNG" and b"IEND" not in tail):
        raise InputError(f"{path}: the {fmt} file is truncated")


def read_image(path: Path | str, flags: int | None = None, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """The image in ``path`` as OpenCV decodes it with ``flags`` (default ``IMREAD_UNCHANGED``:
    grey H x W or BGR(A) H x W x C, 8 or 16 bit as stored), upright. InputError where it cannot
    be read, is truncated or has more than ``max_pixels``."""
    import cv2

    check_file(path, max_pixels)
    flags = cv2.IMREAD_UNCHANGED if flags is None else flags
    if flags != cv2.IMREAD_UNCHANGED:  # UNCHANGED always ignores it; any other flag must be told
        flags |= cv2.IMREAD_IGNORE_ORIENTATION
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InputError(f"{path}: cannot read the image")
    return upright(img, exif_orientation(path))


def read_rgb(path: Path | str, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """A colour image file as RGB, H x W x 3 (alpha dropped; depth as stored), upright."""
    import cv2

    bgr = read_image(path, max_pixels=max_pixels)
    if bgr.ndim != 3:
        raise InputError(f"{path}: not a colour image")
    return np.ascontiguousarray(cv2.cvtColor(bgr[..., :3], cv2.COLOR_BGR2RGB))


def read_grey(path: Path | str) -> np.ndarray:
    """An image file as one channel, H x W (a colour one converted to grey), upright."""
    import cv2

    return read_image(path, cv2.IMREAD_GRAYSCALE)


def size_note(path: Path | str, shape: tuple[int, ...]) -> str:
    """``WxH`` of an image read upright from ``path``, and where its EXIF orientation turned it,
    the stored size and the tag: what a user needs to see when two images do not fit."""
    H, W = shape[:2]
    o = exif_orientation(path)
    if o in (5, 6, 7, 8):
        return f"{W}x{H} (stored {H}x{W}, EXIF orientation {o}: shown turned)"
    if o != 1:
        return f"{W}x{H} (EXIF orientation {o})"
    return f"{W}x{H}"


def _png_exif(path: Path) -> bytes | None:
    """The payload of a PNG's eXIf chunk, found by skipping from chunk header to chunk header."""
    with open(path, "rb") as f:
        if f.read(8) != b"\x89PNG\r\n\x1a\n":
            return None
        while True:
            head = f.read(8)
            if len(head) < 8:
                return None
            length, kind = struct.unpack(">I4s", head)
            if kind == b"eXIf":
                return f.read(length)
            if kind == b"IEND":
                return None
            f.seek(length + 4, 1)  # the data and its CRC


def undistort(rgb: np.ndarray, depth: np.ndarray, intrinsics):
    """The images as a pinhole camera with the same K would see them, and those intrinsics without
    distortion (OpenCV's k1 k2 p1 p2 k3 [k4 k5 k6]): every stage projects with the pinhole model.
    Colour is interpolated; depth takes the nearest pixel (an average across a cable's edge would
    invent a surface between it and what lies below); pixels that come from outside the image are
    black and NaN. Without distortion the images come back as they are."""
    import dataclasses

    import cv2

    D = np.asarray(intrinsics.distortion, float)
    if not np.any(D):
        return rgb, depth, intrinsics
    K = intrinsics.matrix()
    size = (intrinsics.width, intrinsics.height)
    mx, my = cv2.initUndistortRectifyMap(K, D, None, K, size, cv2.CV_32FC1)
    rgb = cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    depth = cv2.remap(depth.astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                      borderValue=float("nan"))
    return rgb, depth, dataclasses.replace(intrinsics, distortion=[0.0] * 5)
