"""The augment/ transforms on real arrays: exact flips, per-channel noise, physical fog."""

from __future__ import annotations

import numpy as np
import pytest
from artuga.augment import (
    CONDITIONS,
    WEATHER_CONDITIONS,
    AugmentConfig,
    Pipeline,
    Step,
    apply_condition,
    brightness,
    build_pipeline,
    condition_label,
    drop_modalities,
    flip_boxes,
    fog,
    hflip,
    random_drop,
    salt_pepper,
    vflip,
    zoom,
    zoom_boxes,
)
from artuga.augment.dataset import PAPER_GROWTH, plan_copies
from artuga.augment.demo import demo_image
from artuga.augment.fog import optical_depth, smooth_noise
from artuga.augment.ranges import parse_modalities, parse_percent_range, parse_probability
from artuga.core.errors import UsageError
from hypothesis import given, settings
from hypothesis import strategies as st


def _image(h: int = 120, w: int = 160, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _boxes(h: int, w: int, n: int = 20, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0, w, (n, 2)), axis=1)
    y = np.sort(rng.uniform(0, h, (n, 2)), axis=1)
    b = np.stack([x[:, 0], y[:, 0], x[:, 1], y[:, 1]], axis=1)
    b[0] = [0, 0, w, h]
    b[1] = [10, 20, 20, 30]
    return b


def test_flipped_pixels_equal_np_flip():
    img = _image(120, 160)
    b = _boxes(120, 160)
    out_h, bh, dh = hflip(img, b)
    out_v, bv, dv = vflip(img, b)
    np.testing.assert_array_equal(out_h, np.flip(img, axis=1))
    np.testing.assert_array_equal(out_v, np.flip(img, axis=0))
    assert (dh, dv) == ("hflip", "vflip")
    assert out_h.dtype == np.uint8 and out_h.shape == img.shape


def test_flipped_boxes_exact_continuous_coordinates():
    b = np.array([[10.0, 20.0, 20.0, 30.0]])
    # columns 10..19 of a 160-wide image become columns 140..149: xmin 140, xmax 150
    np.testing.assert_array_equal(flip_boxes(b, 160, 1), [[140.0, 20.0, 150.0, 30.0]])
    np.testing.assert_array_equal(flip_boxes(b, 120, 0), [[10.0, 90.0, 20.0, 100.0]])
    b = _boxes(120, 160)
    np.testing.assert_allclose(flip_boxes(flip_boxes(b, 160, 1), 160, 1), b, atol=1e-12)
    area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    f = flip_boxes(b, 120, 0)
    np.testing.assert_allclose((f[:, 2] - f[:, 0]) * (f[:, 3] - f[:, 1]), area)


@settings(max_examples=200, deadline=None)
@given(w=st.integers(1, 400), h=st.integers(1, 400), data=st.data())
def test_flip_boxes_property(w, h, data):
    x = sorted(data.draw(st.floats(0, w, allow_nan=False), label="x") for _ in range(2))
    y = sorted(data.draw(st.floats(0, h, allow_nan=False), label="y") for _ in range(2))
    b = np.array([[x[0], y[0], x[1], y[1]]])
    for axis, size in ((1, w), (0, h)):
        f = flip_boxes(b, size, axis)
        assert (f[:, 0] <= f[:, 2]).all() and (f[:, 1] <= f[:, 3]).all()
        assert f.min() >= 0 and f[:, [0, 2]].max() <= w and f[:, [1, 3]].max() <= h
        np.testing.assert_allclose((f[:, 2] - f[:, 0]) * (f[:, 3] - f[:, 1]),
                                   (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(flip_boxes(f, size, axis), b, atol=1e-9)


@pytest.mark.parametrize("which", ["h", "v"])
def test_flipped_boxes_equal_albumentations(which):
    A = pytest.importorskip("albumentations", reason="albumentations (dev extra) is not installed")
    h, w = 120, 160
    img = _image(h, w)
    b = _boxes(h, w)
    t = A.HorizontalFlip(p=1.0) if which == "h" else A.VerticalFlip(p=1.0)
    comp = A.Compose([t], bbox_params=A.BboxParams(format="pascal_voc", label_fields=["labels"]))
    res = comp(image=img, bboxes=b, labels=list(range(len(b))))
    ours_img, ours_b, _ = (hflip if which == "h" else vflip)(img, b)
    np.testing.assert_array_equal(ours_img, res["image"])
    theirs = np.asarray(res["bboxes"], dtype=float)
    order = np.asarray(res["labels"], dtype=int)
    assert len(order) == len(b)
    # albumentations computes in float32 on normalized boxes: agree to float32 precision at 160 px
    np.testing.assert_allclose(ours_b[order], theirs, rtol=0, atol=1e-4)


def test_negatives_stay_negative_through_every_op():
    img = _image(64, 64)
    neg = np.full((1, 4), np.nan)
    empty = np.zeros((0, 4))
    pipe = build_pipeline(AugmentConfig(hflip=1.0, vflip=1.0, salt_pepper=0.01, brightness=(-50, 50),
                                        fog=(10, 90), drop=("lidar",), drop_p=1.0, brightness_p=1.0, fog_p=1.0,
                                        zoom=(1.5, 2.0), zoom_p=1.0, weather_on="any"))
    _, nb, ops = pipe(img, neg, np.random.default_rng(0))
    assert np.isnan(nb).all() and nb.shape == (1, 4)
    assert ops[:2] == ["hflip", "vflip"] and ops[2].startswith("zoom x")
    _, nb, _ = pipe(img, empty, np.random.default_rng(0))
    assert nb.shape == (0, 4)


@settings(max_examples=40, deadline=None)
@given(st.floats(1.0, 4.0), st.integers(0, 2**31 - 1))
def test_zoomed_box_follows_the_pixels(factor, seed):
    """A white square's zoomed pixels lie where the zoomed box says (to the bilinear blur's pixel)."""
    img = np.zeros((96, 128, 3), np.uint8)
    img[30:62, 40:88] = 255
    box = np.array([[40.0, 30.0, 88.0, 62.0]])
    out, nb, desc = zoom(img, box, np.random.default_rng(seed), factor=factor)
    assert out.shape == img.shape and desc == f"zoom x{factor:.2f}"
    if np.isnan(nb).any():  # cut to less than POSITIVE_MIN_FRACTION of the box and of the image
        return
    ys, xs = np.nonzero(out[..., 0] >= 128)
    np.testing.assert_allclose([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], nb[0], atol=1.01)
    # the window holds the box centre: the centre stays in view
    assert nb[0, 0] <= 128 and nb[0, 2] >= 0 and (nb[0, 2] - nb[0, 0]) > 0


def test_zoom_box_rule_and_identity():
    img = _image(64, 64)
    out, nb, _ = zoom(img, np.array([[8.0, 8.0, 24.0, 24.0]]), np.random.default_rng(0), factor=1.0)
    np.testing.assert_array_equal(out, img)
    np.testing.assert_allclose(nb, [[8.0, 8.0, 24.0, 24.0]])
    # a window showing 25 % of a small box drops it; 50 % keeps it, clipped to the image
    assert np.isnan(zoom_boxes(np.array([[0.0, 0.0, 8.0, 8.0]]), 4.0, 4.0, 0.5, (64, 64))).all()
    np.testing.assert_allclose(zoom_boxes(np.array([[0.0, 0.0, 8.0, 8.0]]), 4.0, 0.0, 0.5, (64, 64)),
                               [[0.0, 0.0, 8.0, 16.0]])
    # a box that fills a third of the image after the zoom stays a positive however much is cut
    np.testing.assert_allclose(zoom_boxes(np.array([[0.0, 0.0, 64.0, 64.0]]), 16.0, 16.0, 0.5, (64, 64)),
                               [[0.0, 0.0, 64.0, 64.0]])
    assert np.isnan(zoom_boxes(np.full((1, 4), np.nan), 0.0, 0.0, 0.5, (64, 64))).all()
    with pytest.raises(ValueError, match="zoom factor"):
        zoom(img, np.zeros((0, 4)), np.random.default_rng(0), factor=0.5)


def test_salt_pepper_fraction_values_and_independent_masks():
    h, w, p = 400, 400, 0.05
    img = np.full((h, w, 3), 128, np.uint8)
    out, b, desc = salt_pepper(img, np.zeros((0, 4)), np.random.default_rng(3), amount=p)
    assert desc == "salt_pepper(0.05)" and b.shape == (0, 4)
    hit = out != 128
    assert set(np.unique(out[hit]).tolist()) == {0, 255}
    n = h * w
    sigma = np.sqrt(p * (1 - p) / n)
    for c in range(3):
        assert abs(hit[..., c].mean() - p) < 5 * sigma, c
        salt = (out[..., c] == 255).sum() / hit[..., c].sum()
        assert abs(salt - 0.5) < 0.03
    # independent masks: a pixel hit in two channels is as rare as p**2 (a shared mask would give p)
    both = (hit[..., 0] & hit[..., 1]).mean()
    assert abs(both - p * p) < 5 * np.sqrt(p * p / n)
    assert not (hit[..., 0] == hit[..., 1]).all()
    np.testing.assert_array_equal(img, 128)  # the input is not modified


def test_salt_pepper_paper_amount_on_small_images():
    rng = np.random.default_rng(0)
    img = np.full((160, 160, 3), 128, np.uint8)
    hits = np.zeros(3)
    for _ in range(200):
        out, _, _ = salt_pepper(img, np.zeros((0, 4)), rng, amount=0.002)
        hits += (out != 128).sum(axis=(0, 1))
    frac = hits / (200 * 160 * 160)
    sigma = np.sqrt(0.002 * 0.998 / (200 * 160 * 160))
    assert np.all(np.abs(frac - 0.002) < 5 * sigma), frac
    out, _, _ = salt_pepper(img, np.zeros((0, 4)), rng, amount=0.0)
    np.testing.assert_array_equal(out, img)
    out, _, _ = salt_pepper(img, np.zeros((0, 4)), rng, amount=1.0)
    assert set(np.unique(out).tolist()) <= {0, 255}


@pytest.mark.parametrize("percent", [-90, -50, -10, 10, 50, 90])
def test_brightness_changes_visual_only_multiplicatively(percent):
    img = _image(50, 70)
    b = _boxes(50, 70)
    out, nb, desc = brightness(img, b, None, percent=percent)
    np.testing.assert_array_equal(out[..., 1], img[..., 1])
    np.testing.assert_array_equal(out[..., 2], img[..., 2])
    expected = np.clip(np.rint(img[..., 0].astype(float) * (1 + percent / 100)), 0, 255)
    np.testing.assert_array_equal(out[..., 0], expected)
    np.testing.assert_array_equal(nb, b)
    assert desc == f"brightness({percent:+.1f}%)"


def test_brightness_follows_the_channel_order():
    img = _image(20, 20)
    out, _, _ = brightness(img, np.zeros((0, 4)), None, percent=-50, channels=("lidar", "visual", "thermal"))
    np.testing.assert_array_equal(out[..., 0], img[..., 0])
    np.testing.assert_array_equal(out[..., 2], img[..., 2])
    assert (out[..., 1] <= img[..., 1]).all() and (out[..., 1] < img[..., 1]).any()
    black, _, _ = brightness(img, np.zeros((0, 4)), None, percent=-100)
    assert (black[..., 0] == 0).all()


def test_smooth_noise_is_smooth_and_in_range():
    n = smooth_noise(160, 160, np.random.default_rng(0))
    assert n.shape == (160, 160) and n.dtype == np.float32
    assert n.min() >= 0.0 and n.max() <= 1.0 and n.max() - n.min() > 0.9
    assert np.abs(np.diff(n, axis=1)).max() < 0.1  # no pixel-level noise
    tau = optical_depth(160, 160, np.random.default_rng(0), 0.5)
    assert abs(float(np.exp(-tau).mean()) - 0.5) < 0.12


def test_fog_changes_pixels_never_boxes_and_each_modality_its_own_way():
    rng = np.random.default_rng(7)
    img, box = demo_image(rng, 160, positive=True)
    b = np.array([box])
    out, nb, desc = fog(img, b, np.random.default_rng(1), percent=70)
    np.testing.assert_array_equal(nb, b)
    assert desc == "fog(70.0%)"
    for c in range(3):
        assert (out[..., c] != img[..., c]).mean() > 0.05, c
    vis_in, vis_out = img[..., 0].astype(float), out[..., 0].astype(float)
    th_in, th_out = img[..., 1].astype(float), out[..., 1].astype(float)
    # visual: contrast lost and pulled up towards the bright airlight
    assert vis_out.std() < 0.6 * vis_in.std() and vis_out.mean() > vis_in.mean()
    # thermal: contrast attenuated, but less than the visual one, around the same mean level
    assert vis_out.std() / vis_in.std() < th_out.std() / th_in.std() < 1.0
    assert abs(th_out.mean() - th_in.mean()) < 3
    # LiDAR: fewer real returns, some near false returns where there was none
    li_in, li_out = img[..., 2], out[..., 2]
    assert (li_out[li_in > 0] > 0).mean() < 0.9
    false = (li_out > 0) & (li_in == 0)
    assert false.any() and li_out[false].max() <= 48


def test_fog_grows_with_intensity_and_is_reproducible():
    rng = np.random.default_rng(2)
    img, _ = demo_image(rng, 160)
    stds, returns = [], []
    for pct in (10, 50, 90, 100):
        out, _, _ = fog(img, np.zeros((0, 4)), np.random.default_rng(5), percent=pct)
        stds.append(out[..., 0].std())
        returns.append(int((out[..., 2] > 48).sum()))
    assert stds == sorted(stds, reverse=True)
    assert returns == sorted(returns, reverse=True)
    a, _, _ = fog(img, np.zeros((0, 4)), np.random.default_rng(9), percent=60)
    c, _, _ = fog(img, np.zeros((0, 4)), np.random.default_rng(9), percent=60)
    np.testing.assert_array_equal(a, c)
    r, _, _ = fog(img, np.zeros((0, 4)), np.random.default_rng(9), percent=60, lidar_encoding="range")
    assert not np.array_equal(r[..., 2], a[..., 2])
    np.testing.assert_array_equal(r[..., :2], a[..., :2])


def test_modality_dropout():
    img = _image(30, 30)
    out, _, desc = drop_modalities(img, np.zeros((0, 4)), None, drop=("thermal",))
    assert (out[..., 1] == 0).all() and desc == "drop(thermal)"
    np.testing.assert_array_equal(out[..., [0, 2]], img[..., [0, 2]])
    rng = np.random.default_rng(0)
    for _ in range(50):  # p=1 on all three: one always survives
        out, _, desc = random_drop(img, np.zeros((0, 4)), rng, ("visual", "thermal", "lidar"), 1.0)
        alive = [(out[..., c] != 0).any() for c in range(3)]
        assert sum(alive) == 1 and desc is not None and desc.count("+") == 1
    out, _, desc = random_drop(img, np.zeros((0, 4)), rng, ("lidar",), 0.0)
    assert desc is None and np.array_equal(out, img)


def test_pipeline_probabilities_and_determinism():
    img = _image(40, 40)
    b = _boxes(40, 40, 3)
    pipe = build_pipeline(AugmentConfig(hflip=0.5, vflip=0.5, salt_pepper=0.002, brightness=(-50, 50),
                                        fog=(50, 90), brightness_p=1.0, fog_p=1.0))
    x1, b1, o1 = pipe(img, b, np.random.default_rng([0, 3, 1]))
    x2, b2, o2 = pipe(img, b, np.random.default_rng([0, 3, 1]))
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(b1, b2)
    assert o1 == o2
    flips = {"hflip": 0, "vflip": 0}
    rng = np.random.default_rng(1)
    for _ in range(400):
        _, _, ops = Pipeline((Step("hflip", 0.5), Step("vflip", 0.5)))(img, b, rng)
        for o in ops:
            flips[o] += 1
    assert 160 < flips["hflip"] < 240 and 160 < flips["vflip"] < 240
    out, nb, ops = Pipeline(())(img, b, rng)
    assert ops == [] and np.array_equal(out, img) and out is not img


def test_weather_conditions_of_table_iii():
    assert WEATHER_CONDITIONS == ("bright10", "bright50", "bright90", "dark10", "dark50", "dark90",
                                  "fog10-50", "fog50-90", "fog90-100")
    assert condition_label("fog50-90") == "Fog [50%,90%]" and "none" in CONDITIONS
    img, box = demo_image(np.random.default_rng(4), 96)
    b = np.array([box])
    for cond in WEATHER_CONDITIONS:
        out, nb, desc = apply_condition(img, cond, np.random.default_rng(0), b)
        np.testing.assert_array_equal(nb, b)
        assert out.shape == img.shape and not np.array_equal(out, img), cond
        if cond.startswith(("bright", "dark")):
            np.testing.assert_array_equal(out[..., 1:], img[..., 1:])
        else:
            pct = float(desc[4:-2])
            lo, hi = (float(v) for v in cond[3:].split("-"))
            assert lo <= pct <= hi
    out, _, desc = apply_condition(img, "none", np.random.default_rng(0))
    assert desc == "none" and np.array_equal(out, img)
    with pytest.raises(ValueError, match="unknown condition"):
        apply_condition(img, "rain", np.random.default_rng(0))


def test_parse_ranges():
    assert parse_percent_range("50-90", "--fog", 0, 100) == (50, 90)
    assert parse_percent_range("-90--10", "--brightness", -100, 1000) == (-90, -10)
    assert parse_percent_range("-50-50", "--brightness", -100, 1000) == (-50, 50)
    assert parse_percent_range("30", "--fog", 0, 100) == (30, 30)
    for bad in ("90-50", "abc", "10-", "-5-20", "50-101"):
        with pytest.raises(UsageError, match="--fog"):
            parse_percent_range(bad, "--fog", 0, 100)
    assert parse_modalities("lidar, thermal", ("visual", "thermal", "lidar")) == ("lidar", "thermal")
    with pytest.raises(UsageError, match="--drop"):
        parse_modalities("radar", ("visual", "thermal", "lidar"))
    with pytest.raises(UsageError, match="--hflip"):
        parse_probability("2", "--hflip")


def test_default_copies_reproduce_the_papers_growth():
    train = np.arange(731)
    per = plan_copies(914, train, None, seed=0)
    assert 914 + per.sum() == 6890 and per.max() - per.min() <= 1
    assert round(100 * PAPER_GROWTH) == 754
    assert plan_copies(10, np.arange(8), 3, 0).tolist() == [3] * 8
