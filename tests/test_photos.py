"""sim new-photos: photo-like images of cables on a dark cloth with per-cable truth (dlo/sim/photos.py)."""

import dataclasses

import cv2
import numpy as np

from dlo.experiments.segmentation import dataset_scenes
from dlo.config import to_toml
from dlo.sim.photos import PhotoConfig, make_photo, render_photo
from tests.conftest import run_dlo

# Half the real photos' size (and their cables' scale), so that a render takes ~0.15 s.
SMALL = dict(size=(448, 336), diameter_px=(5.0, 11.0), length_px=(500.0, 1200.0), loop_radius=(15.0, 55.0),
             meander_radius=(60.0, 200.0))


def small(**changes) -> PhotoConfig:
    return dataclasses.replace(PhotoConfig(), **{**SMALL, **changes})


def test_a_photo_has_its_size_and_one_disjoint_mask_per_cable_on_the_cable():
    cfg = small(colours=[(0.9, 0.9, 0.88)])
    rgb, masks, lines = render_photo(3, cfg)
    W, H = cfg.size
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert masks.dtype == bool and masks.shape[1:] == (H, W) and 1 <= len(masks) <= 4
    assert len(lines) == len(masks) and all(q.ndim == 2 and q.shape[1] == 2 for q in lines)
    assert masks.sum(0).max() == 1  # disjoint
    grey = rgb.mean(2)
    covered = masks.any(0)
    near = cv2.dilate(covered.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    cloth = np.percentile(grey[~near], 99)
    for m in masks:
        assert m.sum() > 200
        assert np.median(grey[m]) > cloth + 30  # the truth lies on the (white) cable, not on the cloth


def test_the_same_seed_gives_the_same_bytes():
    cfg = small()
    a, b, c = make_photo(11, cfg), make_photo(11, cfg), make_photo(12, cfg)
    assert a.jpeg == b.jpeg and np.array_equal(a.masks, b.masks)
    assert all(np.array_equal(p, q) for p, q in zip(a.centrelines, b.centrelines))
    assert a.jpeg != c.jpeg
    decoded = cv2.imdecode(np.frombuffer(a.jpeg, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert np.array_equal(decoded, a.rgb)  # the image returned is the JPEG's


def _intersections(p, q, same):
    """Brute force: points where polyline p's segments cross polyline q's (every pair of segments)."""
    a, b = p[:-1, None], p[1:, None]
    c, d = q[None, :-1], q[None, 1:]
    r, t, ac = b - a, d - c, c - a
    den = r[..., 0] * t[..., 1] - r[..., 1] * t[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (ac[..., 0] * t[..., 1] - ac[..., 1] * t[..., 0]) / den
        v = (ac[..., 0] * r[..., 1] - ac[..., 1] * r[..., 0]) / den
    hit = (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    if same:
        hit &= np.triu(np.ones(hit.shape, bool), 2)
    return (a + u[..., None] * r)[hit].reshape(-1, 2)


def test_multi_cable_photos_cross_and_the_later_cable_lies_on_top():
    cfg = small(cables=(2, 4))
    W, H = cfg.size
    over = total = 0
    for seed in range(4):
        _, masks, lines = render_photo(seed, cfg)
        lines = [q[::3] for q in lines]
        found = 0
        for i in range(len(lines)):
            for j in range(i, len(lines)):
                for x, y in _intersections(lines[i], lines[j], same=i == j):
                    if 2 <= x < W - 2 and 2 <= y < H - 2:
                        found += 1
                        if i < j:
                            total += 1
                            over += masks[j][int(round(y)), int(round(x))]
        assert found >= 1, f"seed {seed}: no crossing in the frame"
    # where two cables cross, the later one is seen (a third one lying over both aside)
    assert total >= 4 and over >= 0.8 * total, (over, total)


def test_new_photos_writes_the_dataset_layout(tmp_path):
    cfg = small()
    (tmp_path / "small.toml").write_text(to_toml(cfg))
    out = tmp_path / "set"
    r = run_dlo("sim", "new-photos", "--count", 2, "--seed", 7, "--out", out, "--config", tmp_path / "small.toml")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert {"00000.jpg", "00000.txt", "00000_mask_0.png", "00000_mask_all.png", "00001.jpg"} <= set(names)
    scenes = list(dataset_scenes(out, None))
    assert [p.name for p, _, _ in scenes] == ["00000.jpg", "00001.jpg"]
    for k, (path, rgb, truth) in enumerate(scenes):
        ref_rgb, ref_masks, _ = render_photo(7 + k, cfg)
        assert np.array_equal(rgb, ref_rgb) and np.array_equal(truth, ref_masks)
        rows = path.with_suffix(".txt").read_text().splitlines()
        assert len(rows) == len(truth)
        for row in rows:
            values = [int(v) for v in row.split()]
            assert len(values) == 1 + 2 * values[0]  # n, then n points
        union = cv2.imread(str(out / f"{path.stem}_mask_all.png"), cv2.IMREAD_GRAYSCALE) > 127
        assert np.array_equal(union, truth.any(0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set", "small.toml"]  # no temp folder left


def _one_line_error(r):
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    return r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr


def test_bad_input_exits_2_and_writes_nothing(tmp_path):
    r = run_dlo("sim", "new-photos", "--count", 0, "--out", tmp_path / "a")
    assert _one_line_error(r) and "--count" in r.stderr and not (tmp_path / "a").exists()
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "keep.txt").write_text("x")
    r = run_dlo("sim", "new-photos", "--count", 1, "--out", taken)
    assert _one_line_error(r) and sorted(p.name for p in taken.iterdir()) == ["keep.txt"]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run_dlo("sim", "new-photos", "--count", 1, "--out", blocker / "set")
    assert _one_line_error(r) and "not a folder" in r.stderr
    r = run_dlo("sim", "new-photos", "--count", 1, "--out", tmp_path / "b", "--set", "cables=[0, 2]")
    assert _one_line_error(r) and not (tmp_path / "b").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "taken"]
