"""Heightfields: generator invariants and shapes, parameter validation, file round trips
(row flip included), bad files, photographed textures, albedo."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import OpenEXR
import pytest

from study.core import heightfield as hf
from study.core.heightfield import (
    GENERATORS,
    MAX_SIDE,
    TEXTURES,
    HeightfieldError,
    load_image,
    load_texture,
    make_albedo,
    make_heightfield,
    resample,
    save_image,
    validate_params,
)

RANDOM = {"bricks", "cobblestones", "spikes", "fbm"}


def exr_write(path: Path, channels: dict[str, np.ndarray]) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {k: np.ascontiguousarray(v) for k, v in channels.items()}  # strided arrays break
    OpenEXR.File(header, channels).write(str(path))


def exr_read(path: Path) -> dict[str, np.ndarray]:
    return {
        k: v.pixels for k, v in OpenEXR.File(str(path), separate_channels=True).channels().items()
    }


def png_write_raw(path: Path, pixels: np.ndarray) -> None:
    """A minimal PNG encoder (for 16-bit RGB, which Pillow cannot write)."""
    height, width = pixels.shape[:2]
    color_type = {1: 0, 2: 4, 3: 2, 4: 6}[1 if pixels.ndim == 2 else pixels.shape[2]]
    big_endian = pixels.astype(f">u{pixels.dtype.itemsize}")
    raw = b"".join(b"\x00" + big_endian[i].tobytes() for i in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, pixels.dtype.itemsize * 8, color_type, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


# --------------------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------------------


def test_registry_declares_every_generator() -> None:
    assert set(GENERATORS) == {
        "flat",
        "sine",
        "bricks",
        "cobblestones",
        "stairs",
        "spikes",
        "fbm",
        "step_edge",
    }
    assert {name for name, g in GENERATORS.items() if g.random} == RANDOM
    for name, gen in GENERATORS.items():
        assert gen.name == name and gen.doc
        for key, param in gen.params.items():
            assert param.kind in (float, int, bool), key
            assert isinstance(param.default, param.kind), key
            assert param.doc, key
            if param.kind is not bool:
                assert param.min <= param.default <= param.max, key
        # The defaults validate and come back unchanged.
        assert validate_params(name, {}, "t") == {k: p.default for k, p in gen.params.items()}


@pytest.mark.parametrize("name", sorted(GENERATORS))
@pytest.mark.parametrize("resolution", [1, 2, 3, 17, 64])
def test_generator_invariants(name: str, resolution: int) -> None:
    depth = GENERATORS[name](resolution, seed=5)
    assert depth.shape == (resolution, resolution)
    assert depth.dtype == np.float32 and depth.flags.c_contiguous
    assert np.all(np.isfinite(depth)) and depth.min() >= 0.0 and depth.max() <= 1.0
    np.testing.assert_array_equal(depth, GENERATORS[name](resolution, seed=5))


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_seed_matters_only_for_random_generators(name: str) -> None:
    a, b = GENERATORS[name](64, seed=0), GENERATORS[name](64, seed=1)
    assert (not np.array_equal(a, b)) == (name in RANDOM)


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_generator_at_1024(name: str) -> None:
    depth = GENERATORS[name](1024, seed=2)
    assert depth.shape == (1024, 1024) and depth.dtype == np.float32
    assert depth.min() >= 0.0 and depth.max() <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_generator_at_4096(name: str) -> None:
    depth = GENERATORS[name](4096, seed=2)
    assert depth.shape == (4096, 4096) and depth.min() >= 0.0 and depth.max() <= 1.0


def test_flat_is_constant() -> None:
    assert np.all(GENERATORS["flat"](16) == 0.0)  # default: the top reference surface
    assert np.all(GENERATORS["flat"](16, depth=0.3) == np.float32(0.3))


def test_sine_direction_and_amplitude() -> None:
    along_u = GENERATORS["sine"](64, frequency=3.0, amplitude=0.4)
    assert np.all(along_u == along_u[:1])  # direction 0: constant along v
    assert along_u.max() <= 0.4 and along_u.max() > 0.39 and along_u.min() < 0.01
    along_v = GENERATORS["sine"](64, frequency=3.0, direction=90.0)
    np.testing.assert_allclose(along_v, along_v[:, :1].repeat(64, axis=1), atol=1e-6)
    # crossed: the product of two waves in [0, 1] stays in [0, amplitude]
    crossed = GENERATORS["sine"](64, crossed=True, amplitude=0.5)
    assert crossed.max() <= 0.5 and not np.all(crossed == crossed[:1])


@pytest.mark.parametrize("steps", [1, 2, 5, 8, 64])
def test_stairs_has_the_requested_levels(steps: int) -> None:
    depth = GENERATORS["stairs"](64, steps=steps, start_depth=0.1, end_depth=0.9)
    levels = np.unique(depth)
    assert len(levels) == steps
    assert np.all(depth == depth[:1])  # steps run along u only
    assert np.all(np.diff(depth[0]) >= 0)  # descending into the surface with u
    expected = np.float32(0.1) if steps == 1 else np.linspace(0.1, 0.9, steps, dtype=np.float32)
    np.testing.assert_allclose(levels, expected, atol=1e-6)
    if 64 % steps == 0:  # equal widths, each 64 / steps texels
        assert np.all(np.unique(depth[0], return_counts=True)[1] == 64 // steps)


def test_stairs_is_discontinuous_and_reversible() -> None:
    up = GENERATORS["stairs"](32, steps=4, start_depth=1.0, end_depth=0.0)
    np.testing.assert_allclose(up[0, [0, 8, 16, 24]], [1.0, 2 / 3, 1 / 3, 0.0], atol=1e-6)
    assert up[0, 7] == up[0, 0] and up[0, 8] != up[0, 7]  # a jump, no ramp


@pytest.mark.parametrize("resolution,count", [(64, 40), (17, 10), (3, 100), (2, 5), (1, 1)])
def test_spikes_are_single_isolated_texels(resolution: int, count: int) -> None:
    depth = GENERATORS["spikes"](resolution, seed=9, count=count)
    tips = depth < 1.0
    expected = min(count, ((resolution + 1) // 2) ** 2)
    assert tips.sum() == expected
    assert np.all(depth[tips] == 0.0) and np.all(depth[~tips] == 1.0)
    # No tip has another tip among its 8 neighbours: every spike is one texel wide.
    padded = np.pad(tips, 1)
    neighbours = sum(
        padded[1 + di : 1 + di + resolution, 1 + dj : 1 + dj + resolution]
        for di in (-1, 0, 1)
        for dj in (-1, 0, 1)
        if (di, dj) != (0, 0)
    )
    assert not np.any(neighbours[tips])


def test_spikes_height_and_base() -> None:
    depth = GENERATORS["spikes"](32, count=4, base_depth=0.8, spike_height=0.5)
    assert set(np.unique(depth).tolist()) == {np.float32(0.3), np.float32(0.8)}
    assert np.all(GENERATORS["spikes"](8, count=0) == 1.0)


def expected_mortar(resolution: int, rows: int, columns: int, width: float) -> np.ndarray:
    """Mortar texels straight from the layout: row joints at v = k / rows, column joints
    at u = (k - shift) / columns with odd courses shifted by half a brick."""
    c = (np.arange(resolution) + 0.5) / resolution
    u, v = np.meshgrid(c, c)
    course = np.floor(v * rows)
    near_row = np.abs(v * rows - np.round(v * rows)) / rows < width / 2
    s = u * columns + 0.5 * (course % 2)
    near_col = np.abs(s - np.round(s)) / columns < width / 2
    return near_row | near_col


def test_bricks_mortar_is_deepest() -> None:
    params = dict(
        rows=4, columns=2, mortar_width=0.05, bevel=0.0, depth_jitter=0.5, mortar_depth=0.9
    )
    depth = GENERATORS["bricks"](64, seed=3, **params)
    mortar = expected_mortar(64, 4, 2, 0.05)
    assert np.all(depth[mortar] == np.float32(0.9))
    assert np.all(depth[~mortar] < 0.9 * 0.5)  # faces: mortar_depth * depth_jitter * U[0, 1)
    # Each brick face is flat (bevel 0) and bricks differ: 4 courses x 2 or 3 bricks.
    faces = np.unique(depth[~mortar])
    assert 4 <= len(faces) <= 4 * 3
    # The odd course is shifted: its joint is at u = 1/4 (texel 16), the even one's at u = 1/2.
    assert depth[24, 16] == np.float32(0.9) and depth[24, 32] < 0.9  # course 1 (v in 1/4..1/2)
    assert depth[8, 32] == np.float32(0.9) and depth[8, 16] < 0.9  # course 0


def test_bricks_bevel_rounds_edges() -> None:
    sharp = GENERATORS["bricks"](128, seed=1, bevel=0.0, depth_jitter=0.0)
    round_ = GENERATORS["bricks"](128, seed=1, bevel=0.03, depth_jitter=0.0)
    assert set(np.unique(sharp).tolist()) == {0.0, 1.0}
    assert len(np.unique(round_)) > 3 and round_.max() == 1.0


def test_cobblestones_stones_and_grooves() -> None:
    depth = GENERATORS["cobblestones"](128, seed=4, cells=8, gap=0.0, roundness=0.0)
    # Flat stones, no grooves: one depth per Voronoi cell, at most cells^2 of them.
    assert 0.9 * 64 <= len(np.unique(depth)) <= 64
    grooved = GENERATORS["cobblestones"](128, seed=4, cells=8, gap=0.1, groove_depth=0.7)
    assert grooved.max() == np.float32(0.7)
    assert 0.02 < np.mean(grooved == np.float32(0.7)) < 0.4  # grooves, not everything
    assert np.all(grooved <= 0.7)


def test_fbm_range_and_octaves() -> None:
    depth = GENERATORS["fbm"](128, seed=1)
    assert depth.min() == 0.0 and depth.max() == 1.0  # normalize = true
    raw = GENERATORS["fbm"](128, seed=1, normalize=False, gradient=False)
    assert 0.0 <= raw.min() and raw.max() < 1.0
    smooth = GENERATORS["fbm"](128, seed=1, octaves=1)
    rough = GENERATORS["fbm"](128, seed=1, octaves=8)
    assert np.abs(np.diff(rough)).mean() > 1.5 * np.abs(np.diff(smooth)).mean()


def test_fbm_is_independent_of_chunking(monkeypatch: pytest.MonkeyPatch) -> None:
    whole = GENERATORS["fbm"](64, seed=3)
    cobbles = GENERATORS["cobblestones"](64, seed=3)
    monkeypatch.setattr(hf, "_CHUNK_TEXELS", 64 * 5)
    np.testing.assert_array_equal(GENERATORS["fbm"](64, seed=3), whole)
    np.testing.assert_array_equal(GENERATORS["cobblestones"](64, seed=3), cobbles)


def test_step_edge_exact_values() -> None:
    depth = GENERATORS["step_edge"](8, edge=0.5, low=0.7)
    assert np.all(depth[:, :4] == 0.0) and np.all(depth[:, 4:] == np.float32(0.7))
    # u == edge exactly (texel 2's center, 2.5 / 8) is "beyond".
    assert np.all(GENERATORS["step_edge"](8, edge=2.5 / 8)[0] == [0, 0, 1, 1, 1, 1, 1, 1])
    assert np.all(GENERATORS["step_edge"](8, edge=0.0) == 1.0)
    assert np.all(GENERATORS["step_edge"](8, edge=1.0) == 0.0)


# --------------------------------------------------------------------------------------
# Parameter validation
# --------------------------------------------------------------------------------------


def test_validate_fills_defaults_and_converts_ints() -> None:
    values = validate_params("bricks", {"rows": 3, "bevel": 0}, "scene.toml")
    assert values["rows"] == 3 and values["columns"] == 4
    assert values["bevel"] == 0.0 and isinstance(values["bevel"], float)
    assert list(values) == list(GENERATORS["bricks"].params)


@pytest.mark.parametrize(
    "generator,params,fragments",
    [
        ("bricks", {"morter_width": 0.1}, ["'morter_width'", "did you mean 'mortar_width'"]),
        ("bricks", {"rows": 2.5}, ["rows = 2.5", "an integer in [1, 1024]", "float"]),
        ("bricks", {"rows": True}, ["rows = True", "not a boolean"]),
        ("bricks", {"mortar_width": 2.0}, ["mortar_width = 2.0", "out of range", "[0, 1]"]),
        ("bricks", {"rows": 0}, ["rows = 0", "[1, 1024]"]),
        ("sine", {"crossed": 1}, ["crossed = 1", "true or false"]),
        ("sine", {"frequency": "4"}, ["frequency = '4'", "a number", "str"]),
        ("sine", {"frequency": float("nan")}, ["frequency = nan"]),
        ("brick", {}, ["unknown heightfield generator 'brick'", "did you mean 'bricks'"]),
    ],
)
def test_validate_errors_name_key_value_and_range(
    generator: str, params: dict, fragments: list[str]
) -> None:
    with pytest.raises(ValueError) as err:
        validate_params(generator, params, "scenes/x.toml: heightfield.params")
    msg = str(err.value)
    assert msg.startswith("scenes/x.toml: heightfield.params: "), msg
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_validate_lists_every_problem() -> None:
    with pytest.raises(HeightfieldError) as err:
        validate_params("fbm", {"octave": 3, "gain": 7.0}, "w")
    assert "did you mean 'octaves'" in str(err.value) and "gain = 7.0" in str(err.value)


def test_generator_call_validates() -> None:
    with pytest.raises(HeightfieldError, match="steps = 0"):
        GENERATORS["stairs"](8, steps=0)
    with pytest.raises(HeightfieldError, match="resolution = 0"):
        GENERATORS["flat"](0)
    with pytest.raises(HeightfieldError, match=f"MAX_SIDE = {MAX_SIDE}"):
        GENERATORS["flat"](MAX_SIDE + 1)
    with pytest.raises(HeightfieldError, match="seed"):
        GENERATORS["fbm"](8, seed=-1)


def test_help_and_describe() -> None:
    text = GENERATORS["bricks"].help()
    assert "mortar_width: a number in [0, 1], default 0.015" in text
    assert GENERATORS["spikes"].describe({"count": 3}, seed=2).startswith("spikes(count=3, ")
    assert "seed 2" in GENERATORS["spikes"].describe({}, seed=2)
    assert "seed" not in GENERATORS["flat"].describe()


# --------------------------------------------------------------------------------------
# Files: round trips and the row flip
# --------------------------------------------------------------------------------------


def test_png8_round_trip_and_row_flip(tmp_path: Path) -> None:
    depth = (np.random.default_rng(0).integers(0, 256, (12, 9)) / 255.0).astype(np.float32)
    depth[0], depth[-1] = 0.0, 1.0  # row 0 (v = 0) shallow, last row deep
    path = save_image(tmp_path / "d.png", depth, bits=8)
    raw = iio.imread(path)
    assert raw.dtype == np.uint8 and raw.shape == (12, 9)
    assert np.all(raw[0] == 255) and np.all(raw[-1] == 0)  # the file's TOP row = last array row
    np.testing.assert_array_equal(load_image(path), depth)


def test_png16_round_trip_keeps_16_bits(tmp_path: Path) -> None:
    k = np.random.default_rng(1).permutation(65536)[:4096].reshape(64, 64)
    depth = (k / 65535.0).astype(np.float32)
    path = save_image(tmp_path / "d.png", depth, bits=16)
    assert iio.imread(path).dtype == np.uint16
    loaded = load_image(path)
    np.testing.assert_array_equal(loaded, depth)
    assert len(np.unique(loaded)) == 4096  # far more levels than 8 bits hold


def test_png16_rgb_keeps_16_bits(tmp_path: Path) -> None:
    """Pillow reduces 16-bit RGB to 8 bits; the loader must not."""
    k = np.arange(6, dtype=np.uint16).reshape(2, 3) * 10001 + 7
    path = tmp_path / "rgb16.png"
    png_write_raw(path, np.repeat(k[..., None], 3, axis=-1))
    np.testing.assert_array_equal(load_image(path), np.flipud(k / 65535.0).astype(np.float32))


def test_rgb_png_is_luminance(tmp_path: Path) -> None:
    gray = np.array([[0, 51], [102, 255]], dtype=np.uint8)
    path = tmp_path / "gray_as_rgb.png"
    iio.imwrite(path, np.repeat(gray[..., None], 3, axis=-1))
    np.testing.assert_array_equal(load_image(path), np.flipud(gray / 255.0).astype(np.float32))
    color = np.zeros((1, 3, 3), dtype=np.uint8)
    color[0, 0, 0], color[0, 1, 1], color[0, 2, 2] = 255, 255, 255
    iio.imwrite(tmp_path / "rgb.png", color)
    np.testing.assert_allclose(
        load_image(tmp_path / "rgb.png")[0], [0.2126, 0.7152, 0.0722], atol=1e-6
    )
    alpha = np.stack([gray, np.full_like(gray, 9)], axis=-1)  # gray + alpha: alpha ignored
    iio.imwrite(tmp_path / "la.png", alpha)
    np.testing.assert_array_equal(
        load_image(tmp_path / "la.png"), np.flipud(gray / 255.0).astype(np.float32)
    )


def test_exr_round_trip_and_row_flip(tmp_path: Path) -> None:
    depth = np.random.default_rng(2).random((10, 7)).astype(np.float32)
    depth[-1] = 1.0
    path = save_image(tmp_path / "d.exr", depth)
    stored = exr_read(path)
    assert list(stored) == ["Y"] and np.all(stored["Y"][0] == 1.0)  # top row of the file
    np.testing.assert_array_equal(load_image(path), depth)


def test_exr_channel_choice(tmp_path: Path) -> None:
    plane = np.random.default_rng(3).random((4, 5)).astype(np.float32)
    exr_write(tmp_path / "rgb.exr", {"R": plane, "G": plane, "B": plane})
    np.testing.assert_array_equal(load_image(tmp_path / "rgb.exr"), np.flipud(plane))
    exr_write(tmp_path / "z.exr", {"Z": plane})
    np.testing.assert_array_equal(load_image(tmp_path / "z.exr"), np.flipud(plane))
    exr_write(tmp_path / "half.exr", {"Y": plane.astype(np.float16)})
    np.testing.assert_array_equal(
        load_image(tmp_path / "half.exr"), np.flipud(plane.astype(np.float16))
    )
    exr_write(tmp_path / "two.exr", {"A": plane, "Z": plane})
    with pytest.raises(HeightfieldError, match="two.exr.*no 'Y' or 'R'"):
        load_image(tmp_path / "two.exr")


def test_npy_round_trip_is_not_flipped(tmp_path: Path) -> None:
    depth = np.random.default_rng(4).random((6, 8)).astype(np.float32)
    path = save_image(tmp_path / "depth.npy", depth)
    np.testing.assert_array_equal(np.load(path), depth)  # the exact array: D[i, j]
    np.testing.assert_array_equal(load_image(path), depth)
    np.save(tmp_path / "u16.npy", np.array([[0, 65535]], dtype=np.uint16))
    np.testing.assert_array_equal(load_image(tmp_path / "u16.npy"), [[0.0, 1.0]])


def test_invert_and_normalize(tmp_path: Path) -> None:
    height = np.array([[0.0, 0.25], [0.5, 1.0]], dtype=np.float32)
    np.save(tmp_path / "h.npy", height)
    np.testing.assert_array_equal(load_image(tmp_path / "h.npy", invert=True), 1.0 - height)
    save_image(tmp_path / "h.exr", height, invert=True)  # stored as height, read back
    np.testing.assert_array_equal(load_image(tmp_path / "h.exr", invert=True), height)
    np.save(tmp_path / "wide.npy", np.array([[-0.5, 0.0], [1.0, 1.5]]))
    with pytest.raises(HeightfieldError) as err:
        load_image(tmp_path / "wide.npy")
    assert "wide.npy" in str(err.value) and "[-0.5, 1.5]" in str(err.value)
    np.testing.assert_allclose(
        load_image(tmp_path / "wide.npy", normalize=True), [[0, 0.25], [0.75, 1]]
    )


def test_a_picture_viewed_from_above_is_upright(tmp_path: Path) -> None:
    """A hand-made PNG whose top row is white: that row is v = 1, the last array row."""
    pixels = np.zeros((4, 4), dtype=np.uint8)
    pixels[0] = 255
    iio.imwrite(tmp_path / "top_white.png", pixels)
    depth = load_image(tmp_path / "top_white.png")
    assert np.all(depth[-1] == 1.0) and np.all(depth[:-1] == 0.0)


# --------------------------------------------------------------------------------------
# Bad files
# --------------------------------------------------------------------------------------


def bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """{case: (path, fragment the message must hold)}."""
    cases: dict[str, tuple[Path, str]] = {}

    def npy(name: str, array: np.ndarray, fragment: str) -> None:
        np.save(tmp_path / f"{name}.npy", array)
        cases[name] = (tmp_path / f"{name}.npy", fragment)

    cases["missing"] = (tmp_path / "nowhere.png", "no such")
    cases["directory"] = (tmp_path, "directory")
    for suffix in (".png", ".exr", ".npy", ".tif"):
        path = tmp_path / f"corrupt{suffix}"
        path.write_bytes(b"\x00\x13 this is not an image \xff" * 7)
        cases[f"corrupt{suffix}"] = (path, "not a readable")
    (tmp_path / "zero_bytes.png").write_bytes(b"")
    cases["zero_bytes"] = (tmp_path / "zero_bytes.png", "not a readable")
    good = tmp_path / "good.png"
    iio.imwrite(good, np.random.default_rng(0).integers(0, 255, (64, 64), dtype=np.uint8))
    (tmp_path / "truncated.png").write_bytes(good.read_bytes()[:200])
    cases["truncated"] = (tmp_path / "truncated.png", "not a readable")
    npy("empty", np.zeros((0, 0), np.float32), "empty")
    npy("empty_rows", np.zeros((0, 5), np.float32), "empty")
    npy("three_d", np.zeros((2, 3, 4), np.float32), "2-D")
    npy("nan", np.array([[0.5, np.nan]], np.float32), "NaN")
    npy("inf", np.array([[0.5, np.inf]], np.float64), "infinite")
    npy("out_of_range", np.array([[0.5, 2.0]], np.float32), "outside [0, 1]")
    npy("int64", np.array([[0, 1]], np.int64), "int64")
    npy("too_large", np.zeros((MAX_SIDE + 1, 1), np.float32), f"MAX_SIDE = {MAX_SIDE}")
    iio.imwrite(tmp_path / "too_large.png", np.zeros((1, MAX_SIDE + 1), np.uint8))
    cases["too_large_png"] = (tmp_path / "too_large.png", f"MAX_SIDE = {MAX_SIDE}")
    exr_write(tmp_path / "too_large.exr", {"Y": np.zeros((MAX_SIDE + 1, 1), np.float16)})
    cases["too_large_exr"] = (tmp_path / "too_large.exr", f"MAX_SIDE = {MAX_SIDE}")
    exr_write(tmp_path / "nan.exr", {"Y": np.array([[0.5, np.nan]], np.float32)})
    cases["nan_exr"] = (tmp_path / "nan.exr", "NaN")
    pages = np.zeros((2, 4, 4), np.uint8)
    iio.imwrite(tmp_path / "pages.tif", pages, is_batch=True)
    cases["multipage"] = (tmp_path / "pages.tif", "frames")
    return cases


def test_every_bad_file_names_itself(tmp_path: Path) -> None:
    for case, (path, fragment) in bad_files(tmp_path).items():
        with pytest.raises(HeightfieldError) as err:
            load_image(path)
        msg = str(err.value)
        assert str(path) in msg, (case, msg)
        assert fragment in msg, (case, fragment, msg)


def test_save_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(HeightfieldError, match="outside"):
        save_image(tmp_path / "x.png", np.full((2, 2), 1.5, np.float32))
    with pytest.raises(HeightfieldError, match="bits"):
        save_image(tmp_path / "x.png", np.zeros((2, 2), np.float32), bits=12)
    with pytest.raises(HeightfieldError, match=r"\.bmp"):
        save_image(tmp_path / "x.bmp", np.zeros((2, 2), np.float32))
    assert not list(tmp_path.iterdir())  # nothing half-written is left


# --------------------------------------------------------------------------------------
# Photographed textures
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", TEXTURES)
def test_texture_loads_offline_in_range(name: str) -> None:
    import skimage.data

    depth = load_texture(name)
    assert depth.shape == (512, 512) and depth.dtype == np.float32
    assert depth.min() == 0.0 and depth.max() == 1.0  # normalized to the full range
    np.testing.assert_array_equal(depth, load_texture(name))
    # Brightness is height: the brightest pixel is depth 0; rows are flipped (row 0 = v = 0).
    photo = np.flipud(getattr(skimage.data, name)()).astype(np.float64)
    expected = 1.0 - (photo - photo.min()) / (photo.max() - photo.min())
    np.testing.assert_allclose(depth, expected, atol=1e-6)
    small = load_texture(name, resolution=64)
    assert small.shape == (64, 64) and small.min() == 0.0 and small.max() == 1.0


def test_unknown_texture_suggests() -> None:
    with pytest.raises(HeightfieldError, match="did you mean 'gravel'"):
        make_heightfield(texture="gravle")


# --------------------------------------------------------------------------------------
# The entry point
# --------------------------------------------------------------------------------------


def test_make_heightfield_sources(tmp_path: Path) -> None:
    bricks = make_heightfield(generator="bricks", resolution=32, seed=2, params={"rows": 3})
    np.testing.assert_array_equal(bricks, GENERATORS["bricks"](32, seed=2, rows=3))
    np.testing.assert_array_equal(
        make_heightfield(
            generator="bricks", resolution=32, seed=2, params={"rows": 3}, invert=True
        ),
        1.0 - bricks,
    )
    depth = np.linspace(0, 1, 16 * 16, dtype=np.float32).reshape(16, 16)
    save_image(tmp_path / "maps" / "ramp.exr", depth)
    native = make_heightfield(file="maps/ramp.exr", base_dir=tmp_path, resolution=None)
    np.testing.assert_array_equal(native, depth)
    np.testing.assert_array_equal(
        make_heightfield(file=tmp_path / "maps/ramp.exr", resolution=16), depth
    )
    small = make_heightfield(file="maps/ramp.exr", base_dir=tmp_path, resolution=8)
    assert small.shape == (8, 8) and small[0, 0] < small[-1, -1]
    gravel = make_heightfield(texture="gravel", resolution=32)
    assert gravel.shape == (32, 32)
    np.testing.assert_allclose(
        make_heightfield(texture="gravel", resolution=32, invert=True), 1.0 - gravel
    )


@pytest.mark.parametrize(
    "kwargs,fragment",
    [
        ({}, "exactly one of generator, file, texture (got none)"),
        ({"generator": "flat", "texture": "brick"}, "(got generator, texture)"),
        ({"texture": "brick", "params": {"rows": 2}}, "params are only for a generator"),
        ({"generator": "flat", "resolution": 0}, "resolution = 0"),
        ({"generator": "flat", "resolution": None}, "needs a resolution"),
        ({"generator": "flats"}, "did you mean 'flat'"),
        ({"file": "nope.png"}, "nope.png: no such heightfield file"),
    ],
)
def test_make_heightfield_errors(kwargs: dict, fragment: str) -> None:
    with pytest.raises(HeightfieldError) as err:
        make_heightfield(**kwargs)
    assert fragment in str(err.value)


def test_resample() -> None:
    depth = GENERATORS["fbm"](64, seed=1)
    assert resample(depth, 64) is not depth and np.array_equal(resample(depth, 64), depth)
    small, big = resample(depth, 16), resample(depth, 128)
    assert small.shape == (16, 16) and big.shape == (128, 128) and small.dtype == np.float32
    assert 0.0 <= small.min() and big.max() <= 1.0
    # a non-square map keeps its aspect: the long side 7 -> 3, the short 5 -> round(15/7) = 2
    np.testing.assert_array_equal(
        resample(np.full((5, 7), 0.25, np.float32), 3), np.full((2, 3), 0.25)
    )


def test_describe() -> None:
    assert hf.describe(generator="stairs", params={"steps": 3}) == (
        "stairs(steps=3, start_depth=0, end_depth=1), 256 x 256"
    )
    assert "seed 4" in hf.describe(generator="fbm", seed=4, resolution=64)
    assert (
        hf.describe(file="a.png", invert=True, resolution=None)
        == "file a.png (height), native size"
    )
    assert hf.describe(texture="brick", resolution=32).startswith("texture brick")


# --------------------------------------------------------------------------------------
# Albedo
# --------------------------------------------------------------------------------------


def test_albedo_constant_and_checker() -> None:
    gray = make_albedo(constant=0.5, resolution=4)
    assert gray.shape == (4, 4, 3) and gray.dtype == np.float32 and np.all(gray == 0.5)
    rgb = make_albedo(constant=(0.1, 0.2, 0.3), resolution=2)
    np.testing.assert_allclose(rgb[1, 1], [0.1, 0.2, 0.3], rtol=1e-6)
    checker = make_albedo(checker=4, resolution=8)
    # 2 x 2 texels per square; the square at the uv origin (row 0 = v = 0, column 0) is dark.
    expected = np.where((np.arange(8)[:, None] // 2 + np.arange(8)[None, :] // 2) % 2, 0.8, 0.2)
    np.testing.assert_allclose(checker[..., 0], expected, rtol=1e-6)
    assert np.all(checker[..., 0] == checker[..., 2])
    # A scene's default constant may stay set beside another source: the other one wins.
    np.testing.assert_array_equal(
        make_albedo(constant=(0.8, 0.8, 0.8), checker=4, resolution=8), checker
    )


def test_albedo_file_srgb_to_linear_and_flip(tmp_path: Path) -> None:
    pixels = np.zeros((2, 2, 3), dtype=np.uint8)
    pixels[0] = 128  # top row of the file -> last array row (v = 1)
    iio.imwrite(tmp_path / "a.png", pixels)
    albedo = make_albedo(file="a.png", base_dir=tmp_path, resolution=None)
    np.testing.assert_allclose(albedo[1], 0.2158605, atol=1e-6)  # sRGB 128 in linear
    assert np.all(albedo[0] == 0.0)
    linear = np.random.default_rng(5).random((3, 4, 3)).astype(np.float32)
    exr_write(tmp_path / "lin.exr", {c: linear[..., i] for i, c in enumerate("RGB")})
    np.testing.assert_allclose(
        make_albedo(file=tmp_path / "lin.exr", resolution=None), np.flipud(linear)
    )
    assert make_albedo(file=tmp_path / "a.png", resolution=16).shape == (16, 16, 3)


def test_albedo_texture_is_linear_gray() -> None:
    albedo = make_albedo(texture="brick", resolution=64)
    assert albedo.shape == (64, 64, 3) and albedo.dtype == np.float32
    assert np.all(albedo[..., 0] == albedo[..., 1]) and np.all(albedo[..., 1] == albedo[..., 2])
    assert 0.0 <= albedo.min() and albedo.max() <= 1.0
    native = make_albedo(texture="brick", resolution=None)
    import skimage.data

    np.testing.assert_allclose(
        native[..., 0], hf.srgb_to_linear(np.flipud(skimage.data.brick()) / 255.0), atol=1e-6
    )


@pytest.mark.parametrize(
    "kwargs,fragment",
    [
        ({}, "give one of"),
        ({"checker": 4, "texture": "brick"}, "exactly one"),
        ({"constant": 1.5}, "must lie in [0, 1]"),
        ({"checker": 0}, "checker = 0"),
        ({"texture": "marble"}, "unknown texture 'marble'"),
        ({"file": "missing.png"}, "missing.png: no such albedo file"),
    ],
)
def test_albedo_errors(kwargs: dict, fragment: str) -> None:
    with pytest.raises(HeightfieldError) as err:
        make_albedo(**kwargs)
    assert fragment in str(err.value)
