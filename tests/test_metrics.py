"""Metrics on hand-made buffer pairs whose answers are known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.core.metrics import METRIC_COLUMNS, MetricOptions, compute, error_images, psnr

H, W = 8, 10
MAP = (16, 32)  # height map rows, columns: one texel is 1/32 in u and 1/16 in v


def buffers(cov: np.ndarray, uv=None, t=1.0, vis=1.0, rad=0.5, fetches=None) -> dict:
    b = {
        "coverage": cov.astype(bool),
        "uv": np.zeros((H, W, 2), np.float32) if uv is None else uv.astype(np.float32),
        "t": np.full((H, W), t, np.float32),
        "visibility": np.broadcast_to(np.float32(vis), (H, W)).astype(np.float32),
        "radiance": np.broadcast_to(np.float32(rad), (H, W, 3)).astype(np.float32),
    }
    if fetches is not None:
        b["fetches_view"] = fetches.astype(np.float32)
        b["fetches_light"] = np.zeros((H, W), np.float32)
    return b


def test_identical_buffers_have_zero_error() -> None:
    cov = np.ones((H, W), bool)
    truth = buffers(cov)
    m = compute(truth, buffers(cov), MAP, 0.1, options=MetricOptions(image=True))
    assert set(m) == set(METRIC_COLUMNS)
    assert m["sil_1miou"] == 0 and m["sil_false_px"] == 0 and m["sil_hole_px"] == 0
    assert m["uv_err_max"] == 0 and m["uv_frac_gt1"] == 0
    assert m["shadow_mad"] == 0 and m["shadow_disagree"] == 0 and m["depth_err_mean"] == 0
    assert m["psnr"] == math.inf and m["flip_mean"] == pytest.approx(0.0, abs=1e-6)
    # no fetch buffers, no timings: cost does not apply, so it is empty, not 0
    assert m["fetches_mean"] is None and m["gpu_ms"] is None


def test_silhouette_counts_and_iou() -> None:
    # truth covers columns 0..5 (48 px), POM columns 2..7 (48 px): both cover 2..5 (32 px),
    # union 0..7 (64 px), so 1 - IoU = 1 - 32/64 = 0.5; false 16 (cols 6, 7), holes 16 (0, 1)
    gt = np.zeros((H, W), bool)
    gt[:, 0:6] = True
    pm = np.zeros((H, W), bool)
    pm[:, 2:8] = True
    m = compute(buffers(gt), buffers(pm), MAP, 0.1)
    assert m["sil_1miou"] == pytest.approx(0.5)
    assert (m["sil_false_px"], m["sil_hole_px"]) == (16, 16)
    sil = error_images(buffers(gt), buffers(pm), MAP)["silhouette"]
    assert (sil == 2).sum() == 16 and (sil == 3).sum() == 16 and (sil == 1).sum() == 32


def test_uv_error_in_texels() -> None:
    # POM's uv is off by (3/32, 4/16): 3 texels in u and 4 in v, so 5 texels (3-4-5) on the
    # left half of the image and exact on the right half.
    cov = np.ones((H, W), bool)
    uv_gt = np.full((H, W, 2), 0.5)
    uv_pom = uv_gt.copy()
    uv_pom[:, : W // 2] += (3 / 32, 4 / 16)
    m = compute(buffers(cov, uv_gt), buffers(cov, uv_pom), MAP, 0.1)
    assert m["uv_err_mean"] == pytest.approx(2.5)
    assert m["uv_err_max"] == pytest.approx(5.0)
    assert m["uv_frac_gt1"] == pytest.approx(0.5)
    assert m["uv_err_p95"] == pytest.approx(5.0)


def test_shadow_metrics_only_where_uv_agrees() -> None:
    # Everything lit in the truth. POM: the top 4 rows have a wrong uv (2 texels) and are
    # dark; of the bottom 4 rows (uv exact), row 4 has visibility 0.25 (disagrees: 0.25 < 0.5)
    # and row 5 has visibility 0.75 (agrees). Over the 40 pixels with uv error < 1:
    # mad = (10 * 0.75 + 10 * 0.25) / 40 = 0.25; disagree = 10 / 40 = 0.25.
    cov = np.ones((H, W), bool)
    uv_pom = np.zeros((H, W, 2))
    uv_pom[:4, :, 0] = 2 / 32
    vis = np.ones((H, W), np.float32)
    vis[:4] = 0.0
    vis[4] = 0.25
    vis[5] = 0.75
    m = compute(buffers(cov), buffers(cov, uv_pom, vis=vis), MAP, 0.1)
    assert m["shadow_mad"] == pytest.approx(0.25)
    assert m["shadow_disagree"] == pytest.approx(0.25)
    soft = compute(buffers(cov), buffers(cov, uv_pom, vis=vis), MAP, 0.1,
                   options=MetricOptions(hard_light=False))
    assert soft["shadow_mad"] == pytest.approx(0.25) and soft["shadow_disagree"] is None
    none = compute(buffers(cov), buffers(cov, vis=vis), MAP, 0.1,
                   options=MetricOptions(shadows=False))
    assert none["shadow_mad"] is None and none["shadow_disagree"] is None


def test_shadow_split_by_light_facing() -> None:
    # Light l = (0.6, 0, 0.8); a normal (0, 0, 1) faces it, (-1, 0, 0) does not. Per row
    # (truth faces, truth V, POM faces, POM V), 10 px each:
    #   0: F 0 F 0 agree           1: F 0 F 1 occlusion       2: F 1 F 0 occlusion
    #   3: F 0 N 0 facing differs but both dark: no disagreement
    #   4: F 1 F 1 agree           5: F 1 F .75 agree (|dV| .25)
    #   6: F 1 N 0 terminator      7: N 0 N 0 agree
    # Column 0 has a 2-texel UV error (POM dark and facing away there): not compared, so
    # the denominator is the 8 x 9 = 72 compared pixels, the same as shadow_disagree's.
    # disagree = 27/72 (rows 1, 2, 6), occlusion = 18/72, terminator = 9/72; occlusion mad
    # over the 45 both-facing pixels (rows 0, 1, 2, 4, 5) = (9 + 9 + 2.25) / 45 = 0.45.
    cov = np.ones((H, W), bool)
    up, away = np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0])
    n_gt = np.broadcast_to(up, (H, W, 3)).copy()
    n_gt[7] = away
    n_pom = n_gt.copy()
    n_pom[[3, 6]] = away
    n_pom[:, 0] = away
    v_gt = np.array([0, 0, 1, 0, 1, 1, 1, 0], np.float32)[:, None].repeat(W, 1)
    v_pom = np.array([0, 1, 0, 0, 1, 0.75, 0, 0], np.float32)[:, None].repeat(W, 1)
    v_pom[:, 0] = 0.0
    uv_pom = np.zeros((H, W, 2))
    uv_pom[:, 0, 0] = 2 / 32
    truth = dict(buffers(cov, vis=v_gt), normal=n_gt.astype(np.float32))
    pom = dict(buffers(cov, uv_pom, vis=v_pom), normal=n_pom.astype(np.float32))
    light = (0.6, 0.0, 0.8)
    m = compute(truth, pom, MAP, 0.1, options=MetricOptions(light_dir=light))
    assert m["shadow_disagree"] == pytest.approx(27 / 72)
    assert m["shadow_occl_disagree"] == pytest.approx(18 / 72)
    assert m["shadow_term_disagree"] == pytest.approx(9 / 72)
    assert m["shadow_occl_mad"] == pytest.approx(0.45)
    soft = compute(truth, pom, MAP, 0.1, options=MetricOptions(hard_light=False, light_dir=light))
    assert soft["shadow_occl_mad"] == pytest.approx(0.45)
    assert soft["shadow_occl_disagree"] is None and soft["shadow_term_disagree"] is None
    unsplit = compute(truth, pom, MAP, 0.1)  # no light direction given: no split
    assert unsplit["shadow_disagree"] == pytest.approx(27 / 72)
    assert unsplit["shadow_occl_disagree"] is None and unsplit["shadow_occl_mad"] is None


def test_normal_floor_is_the_angle_to_the_exact_normal() -> None:
    # A ramp D = j / 31 along u (32 columns): inside the map the exact normal is
    # normalize(ds * 32 / 31, 0, 1); in the border half-texel (u < 1/64) clamp to edge makes
    # it +z. A truth whose normal buffer is +z everywhere is off by atan(0.1 * 32 / 31)
    # inside and by 0 at the border; uncovered pixels do not count.
    from study.core.metrics import normal_floor, surface_normal

    depth = np.tile(np.arange(32, dtype=np.float32) / 31, (4, 1))
    cov = np.ones((H, W), bool)
    cov[0] = False
    uv = np.full((H, W, 2), 0.5)
    uv[:, :2, 0] = 0.25 / 32  # border half-texel
    truth = dict(buffers(cov, uv), normal=np.broadcast_to([0, 0, 1.0], (H, W, 3)).copy())
    f = normal_floor(truth, depth, 0.1)
    slope = math.degrees(math.atan(0.1 * 32 / 31))
    assert f["normal_floor_max_deg"] == pytest.approx(slope)
    assert f["normal_floor_mean_deg"] == pytest.approx(slope * 8 / 10)
    n = surface_normal(depth, np.array([[0.25 / 32, 0.5], [0.5, 0.5]]), 0.1)
    np.testing.assert_allclose(n[0], [0, 0, 1])
    assert normal_floor(dict(truth, coverage=~cov & False), depth, 0.1) == {
        "normal_floor_mean_deg": None, "normal_floor_max_deg": None}


def test_depth_error_in_depth_units() -> None:
    # t differs by 0.02 world units; depth_scale 0.1 on a patch of size 2 makes the height
    # volume 0.2 deep, so the error is 0.1 of it.
    cov = np.ones((H, W), bool)
    m = compute(buffers(cov, t=1.0), buffers(cov, t=1.02), MAP, 0.1, patch_size=2.0)
    assert m["depth_err_mean"] == pytest.approx(0.1, rel=1e-5)


def test_psnr_and_fetch_stats() -> None:
    # radiance off by 0.1 everywhere: MSE 0.01, PSNR = 10 log10(1 / 0.01) = 20 dB
    cov = np.ones((H, W), bool)
    assert psnr(np.full((4, 4, 3), 0.5), np.full((4, 4, 3), 0.6)) == pytest.approx(20.0)
    m = compute(buffers(cov, rad=0.5), buffers(cov, rad=0.6), MAP, 0.1,
                options=MetricOptions(image=True))
    assert m["psnr"] == pytest.approx(20.0, abs=1e-4)
    assert m["flip_mean"] > 0
    # fetches 0..79 over the covered pixels only: the uncovered last column does not count
    f = np.arange(H * W, dtype=np.float32).reshape(H, W)
    pm = cov.copy()
    pm[:, -1] = False
    m = compute(buffers(cov), buffers(pm, fetches=f), MAP, 0.1, timing={"wall_ms": 3.0})
    kept = f[:, :-1]
    assert m["fetches_mean"] == pytest.approx(kept.mean())
    assert m["fetches_max"] == kept.max() and m["wall_ms"] == 3.0


def test_empty_overlap_gives_empty_cells() -> None:
    gt = np.zeros((H, W), bool)
    gt[:, :3] = True
    pm = np.zeros((H, W), bool)
    pm[:, 5:] = True
    m = compute(buffers(gt), buffers(pm), MAP, 0.1)
    assert m["sil_1miou"] == 1.0
    assert m["uv_err_mean"] is None and m["shadow_mad"] is None and m["depth_err_mean"] is None


@pytest.mark.parametrize("elevation", [15, 60])
def test_the_covered_box_gives_every_value_of_the_whole_image(tmp_path, monkeypatch,
                                                              elevation) -> None:
    # the pixel statistics are taken over the bounding box of the covered pixels; over the
    # whole image they must be the same numbers, bit for bit (real renders of a bricks
    # patch that covers part of the image, with shadows and shaded images)
    from study.core import drive, metrics
    from study.core.cache import Cache
    from study.core.scene import load_scene
    from tests.tiny_scenes import tiny_bricks

    path = tiny_bricks(tmp_path / "b.toml", elevation=elevation, size=64)
    path.write_text(path.read_text().replace("[exercises]\n",
                                             "[albedo]\nchecker = 4\n[exercises]\n"
                                             "image_metrics = true\n"))
    setting = drive.settings_of(load_scene(path), truth_spp=4, shadow_rays=4)[0]
    cache = Cache(tmp_path / "cache")
    truth = drive.truth_of(setting, cache)
    whole = (slice(None), slice(None))
    for method, params in (("pom", {"steps": 2}), ("pom", {"steps": 32}), ("flat", {})):
        bufs, _ = drive.render_pom(setting, method, params, cache)
        box = metrics._covered_box(metrics._truth_view(truth.buffers), bufs["coverage"])
        assert (box[0].stop - box[0].start) * (box[1].stop - box[1].start) < 64 * 64
        boxed = drive.score(setting, truth, bufs, cache)
        with monkeypatch.context() as mp:
            mp.setattr(metrics, "_covered_box", lambda view, cov: whole)
            full = drive.score(setting, truth, bufs, cache)
        assert boxed["flip_mean"] is not None and boxed["shadow_disagree"] is not None
        assert boxed == full


def _whole_image_flip(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
    import flip_evaluator

    err, mean, _ = flip_evaluator.evaluate(reference, test, "LDR", inputsRGB=False,
                                           applyMagma=False)
    err = np.asarray(err, np.float32)
    return (err[..., 0] if err.ndim == 3 else err), float(mean)


@pytest.mark.parametrize("seed", range(4))
def test_flip_on_the_crop_is_flip_of_the_whole_image_bit_for_bit(seed: int) -> None:
    # FLIP's error at a pixel depends only on the images within FLIP_REACH_PX of it, and is
    # exactly 0 where they are equal there; its mean is the map's float32 sum in row-major
    # order over H * W. So FLIP of the crop around the differing pixels, put back into a
    # zero map, is the whole image's map, and its sum / (H W) the whole image's mean, to the
    # bit. The background is noise equal in both (not black), so a crop whose clamped edge
    # came too close would show; one region touches the image's edge.
    from study.core import metrics

    rng = np.random.default_rng(seed)
    h, w = 150 + 10 * seed, 170
    reference = rng.random((h, w, 3), dtype=np.float32)
    test = reference.copy()
    for y0, x0, rh, rw in ((40 + seed, 50, 20, 30 + seed), (0, w - 12, 9, 12)):
        region = (slice(y0, y0 + rh), slice(x0, x0 + rw))
        test[region] = np.clip(test[region] + rng.normal(0, 0.1, (rh, rw, 3)), 0, 1)
    want_err, want_mean = _whole_image_flip(reference, test)
    err, mean = metrics.flip(reference, test)
    assert np.array_equal(err, want_err)
    assert mean == want_mean
    assert metrics.flip_mean(reference.copy(), test.copy()) == want_mean
    # the crop is smaller than the image here, so the crop path (not the whole call) ran
    assert max(_evaluated_areas(reference, test)) < h * w


def _evaluated_areas(reference: np.ndarray, test: np.ndarray,
                     base: tuple[np.ndarray, np.ndarray] | None = None) -> list[int]:
    """The pixel counts of the crops _flip_evaluate hands to FLIP for one pair."""
    from study.core import flip_worker, metrics

    areas: list[int] = []
    evaluate = flip_worker.evaluate

    def counted(ref, tst):
        areas.append(ref.shape[0] * ref.shape[1])
        return evaluate(ref, tst)

    flip_worker.evaluate = counted
    try:
        metrics._flip_evaluate(reference, test, base)
    finally:
        flip_worker.evaluate = evaluate
    return areas


def test_flip_from_a_known_map_of_the_same_reference_is_the_whole_images_bit_for_bit(
        monkeypatch) -> None:
    # A sweep's renders of one setting share the reference, and each FLIP starts from the
    # last one's map: only the box where the new test image differs from the last one's is
    # evaluated (grown by FLIP_CROP_MARGIN_PX), the rest of the map is kept. Each map and
    # mean must be the whole-image call's, bit for bit, on a noise background; the margin
    # is the least that is: at 19 pixels some pair comes out wrong.
    from study.core import metrics

    rng = np.random.default_rng(11)
    h, w = 140, 180
    reference = rng.random((h, w, 3), dtype=np.float32)
    tests, test = [], reference.copy()
    test[20:120, 15:170] = np.clip(test[20:120, 15:170] + 0.2, 0, 1)
    for k in range(6):  # each one changes a small region of the one before
        test = test.copy()
        y0, x0 = 25 + 13 * k, 30 + 21 * k
        test[y0:y0 + 9, x0:x0 + 7] = rng.random((9, 7, 3), dtype=np.float32)
        tests.append(test)
    want = [_whole_image_flip(reference, t) for t in tests]
    metrics._FLIPS.clear()
    metrics._BASES.clear()
    for t, (want_err, want_mean) in zip(tests, want, strict=True):
        err, mean = metrics.flip(reference, t)
        assert np.array_equal(err, want_err) and mean == want_mean
    # the last one was evaluated on the box around its own change, not the whole region
    base = (tests[-2], *want[-2])
    assert _evaluated_areas(reference, tests[-1], base) == [(9 + 40) * (7 + 40)]
    monkeypatch.setattr(metrics, "FLIP_CROP_MARGIN_PX", metrics.FLIP_CROP_MARGIN_PX - 1)
    wrong = [not np.array_equal(metrics._flip_evaluate(reference, tests[k],
                                                       (tests[k - 1], *want[k - 1]))[0],
                                want[k][0])
             for k in range(1, len(tests))]
    assert any(wrong)


def test_flip_of_equal_images_is_zero_with_no_call() -> None:
    from study.core import metrics

    image = np.random.default_rng(0).random((64, 80, 3), dtype=np.float32)
    assert _whole_image_flip(image, image.copy())[1] == 0.0
    err, mean = metrics.flip(image, image.copy())
    assert mean == 0.0 and not err.any() and err.shape == (64, 80)


def test_flip_in_worker_processes_is_the_in_process_flip_bit_for_bit() -> None:
    # The sweep runs FLIP in worker processes of one OpenMP thread each (so that it runs
    # beside the GL thread, which it would otherwise hold up on the GIL): the same library
    # on the same bytes gives the same map and mean as the call in this process, whatever
    # the thread count, and from threads asking at once each gets its own answer.
    from concurrent.futures import ThreadPoolExecutor

    from study.core import flip_worker, metrics

    rng = np.random.default_rng(7)
    pairs = []
    for k in range(6):
        reference = rng.random((90 + 7 * k, 120, 3), dtype=np.float32)
        test = reference.copy()
        test[20:60, 30:70 + k] = np.clip(test[20:60, 30:70 + k] + 0.1 * k + 0.05, 0, 1)
        pairs.append((reference, test))
    want = [_whole_image_flip(r, t) for r, t in pairs]
    flip_worker.start(2)
    try:
        assert len(flip_worker._all) == 2
        with ThreadPoolExecutor(3) as pool:
            got = list(pool.map(lambda p: flip_worker.evaluate(*p), pairs))
        metrics._FLIPS.clear()
        metrics._BASES.clear()
        crop_path = [metrics.flip(r, t) for r, t in pairs]
    finally:
        flip_worker.stop()
    for (want_err, want_mean), (err, mean), (map_, crop_mean) in zip(want, got, crop_path,
                                                                     strict=True):
        assert np.array_equal(err, want_err) and mean == want_mean
        assert np.array_equal(map_, want_err) and crop_mean == want_mean
    assert flip_worker._free is None  # stopped: evaluate runs here again
    assert flip_worker.evaluate(*pairs[0])[1] == want[0][1]
