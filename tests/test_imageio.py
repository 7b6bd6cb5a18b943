"""tspbot.imageio: every input kind loads to (H, W, 3) sRGB floats; every bad input is a clear error."""

from __future__ import annotations

import io
import struct
import warnings
import zlib

import numpy as np
import pytest
from PIL import Image

from tspbot.errors import InputError, ParameterError
from tspbot.imageio import DEFAULT_MAX_PIXELS, darkness, downscale_to, load_image

RNG = np.random.default_rng(7)


def _rgb8(h=6, w=9):
    return RNG.integers(0, 256, (h, w, 3), dtype=np.uint8)


def _check(a, shape):
    assert a.shape == shape
    assert a.dtype == np.float64
    assert a.min() >= 0.0
    assert a.max() <= 1.0


def _png16(path, arr: np.ndarray, filters=(0, 1, 2, 3, 4)):
    """Write a 16-bit RGB(A) PNG, row filters cycling through ``filters`` (an encoder, for the test)."""
    h, w, ch = arr.shape
    bpp = 2 * ch
    raw = arr.astype(">u2").reshape(h, w * bpp // 2).view(np.uint8).reshape(h, w * bpp).astype(np.int32)
    prev = np.zeros(w * bpp, np.int32)
    out = bytearray()
    for y in range(h):
        f, cur = filters[y % len(filters)], raw[y]
        left = np.concatenate([np.zeros(bpp, np.int32), cur[:-bpp]])
        ul = np.concatenate([np.zeros(bpp, np.int32), prev[:-bpp]])
        if f == 0:
            enc = cur
        elif f == 1:
            enc = cur - left
        elif f == 2:
            enc = cur - prev
        elif f == 3:
            enc = cur - (left + prev) // 2
        else:
            p = left + prev - ul
            pa, pb, pc = np.abs(p - left), np.abs(p - prev), np.abs(p - ul)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, ul))
            enc = cur - pred
        out += bytes([f]) + bytes((enc & 0xFF).astype(np.uint8))
        prev = cur

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, 2 if ch == 3 else 6, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(out)))
                     + chunk(b"IEND", b""))


# --- input kinds ------------------------------------------------------------------------------------


def test_8bit_rgb_png_exact(tmp_path):
    a = _rgb8()
    Image.fromarray(a).save(tmp_path / "a.png")
    out = load_image(tmp_path / "a.png")
    _check(out, a.shape)
    np.testing.assert_array_equal(out, a / 255.0)


def test_16bit_grey_png_keeps_precision(tmp_path):
    g = RNG.integers(0, 65536, (5, 7)).astype(np.uint16)
    g[0, 0] = 1  # not representable in 8 bits
    Image.fromarray(g).save(tmp_path / "g16.png")
    out = load_image(tmp_path / "g16.png")
    _check(out, (5, 7, 3))
    np.testing.assert_allclose(out[..., 0], g / 65535.0, atol=1e-12)
    np.testing.assert_array_equal(out[..., 0], out[..., 2])


@pytest.mark.parametrize("ch", [3, 4])
def test_16bit_colour_png_keeps_precision(tmp_path, ch):
    a = RNG.integers(0, 65536, (7, 6, ch)).astype(np.uint16)
    if ch == 4:
        a[..., 3] = 65535
        a[0, 0, 3] = 0
    _png16(tmp_path / "c16.png", a)
    out = load_image(tmp_path / "c16.png")
    _check(out, (7, 6, 3))
    exp = a[..., :3] / 65535.0
    if ch == 4:
        exp[0, 0] = 1.0  # fully transparent: white paper
    np.testing.assert_allclose(out, exp, atol=1e-12)


def test_16bit_rgb_tiff_keeps_precision(tmp_path):
    import tifffile  # a runtime dependency (pyproject.toml): its absence fails, never skips

    a = RNG.integers(0, 65536, (4, 5, 3)).astype(np.uint16)
    tifffile.imwrite(tmp_path / "c16.tif", a, photometric="rgb")
    np.testing.assert_allclose(load_image(tmp_path / "c16.tif"), a / 65535.0, atol=1e-12)


def test_greyscale_and_bilevel(tmp_path):
    g = RNG.integers(0, 256, (4, 6), dtype=np.uint8)
    Image.fromarray(g).save(tmp_path / "g.png")
    out = load_image(tmp_path / "g.png")
    for c in range(3):
        np.testing.assert_array_equal(out[..., c], g / 255.0)
    Image.fromarray(g > 128).convert("1").save(tmp_path / "b.png")
    np.testing.assert_array_equal(load_image(tmp_path / "b.png")[..., 1], (g > 128).astype(float))


def test_rgba_composited_on_white(tmp_path):
    a = np.zeros((2, 3, 4), np.uint8)
    a[..., 0] = 200
    a[0, 0, 3] = 0      # transparent -> paper
    a[0, 1, 3] = 255    # opaque -> colour
    a[0, 2, 3] = 51     # 20 % colour over white
    Image.fromarray(a, "RGBA").save(tmp_path / "a.png")
    out = load_image(tmp_path / "a.png")
    np.testing.assert_allclose(out[0, 0], [1, 1, 1])
    np.testing.assert_allclose(out[0, 1], [200 / 255, 0, 0])
    np.testing.assert_allclose(out[0, 2], 0.2 * np.array([200 / 255, 0, 0]) + 0.8, atol=1e-9)


def test_grey_with_alpha_and_float_tiff(tmp_path):
    la = np.zeros((2, 2, 2), np.uint8)
    la[..., 0] = 100
    la[0, 0, 1] = 255
    Image.fromarray(la, "LA").save(tmp_path / "la.png")
    out = load_image(tmp_path / "la.png")
    np.testing.assert_allclose(out[0, 0], 100 / 255)
    np.testing.assert_allclose(out[1, 1], 1.0)
    f = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    Image.fromarray(f, "F").save(tmp_path / "f.tif")
    np.testing.assert_allclose(load_image(tmp_path / "f.tif")[..., 1], f, atol=1e-7)


def test_palette_mode_with_transparency(tmp_path):
    im = Image.new("P", (4, 2))
    im.putpalette([255, 0, 0, 0, 0, 255] + [0] * 762)
    im.putdata([0, 1, 0, 1, 1, 1, 0, 0])
    im.save(tmp_path / "p.png", transparency=1)
    out = load_image(tmp_path / "p.png")
    np.testing.assert_allclose(out[0, 0], [1, 0, 0])
    np.testing.assert_allclose(out[0, 1], [1, 1, 1])  # transparent index -> paper
    im.save(tmp_path / "p.gif")
    _check(load_image(tmp_path / "p.gif"), (2, 4, 3))


def test_cmyk_jpeg_multiplies_inks(tmp_path):
    cmyk = np.zeros((16, 16, 4), np.uint8)
    cmyk[:8, :, 0] = 255          # top: full cyan
    cmyk[8:, :, 3] = 128          # bottom: half black
    Image.fromarray(cmyk, "CMYK").save(tmp_path / "c.jpg", quality=100)
    with Image.open(tmp_path / "c.jpg") as im:
        assert im.mode == "CMYK"
    out = load_image(tmp_path / "c.jpg")
    _check(out, (16, 16, 3))
    np.testing.assert_allclose(out[2:6, 2:14].mean(axis=(0, 1)), [0, 1, 1], atol=0.03)
    np.testing.assert_allclose(out[10:14, 2:14].mean(axis=(0, 1)), [127 / 255] * 3, atol=0.03)


def test_embedded_icc_profile_is_honoured(tmp_path):
    from PIL import ImageCms

    a = _rgb8()
    icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    Image.fromarray(a).save(tmp_path / "icc.png", icc_profile=icc)
    with Image.open(tmp_path / "icc.png") as im:
        assert im.info.get("icc_profile")
    # sRGB -> sRGB through the colour engine: the pixels survive to within rounding
    np.testing.assert_allclose(load_image(tmp_path / "icc.png"), a / 255.0, atol=2.5 / 255)


def test_exif_orientation_applied(tmp_path):
    a = np.zeros((4, 8, 3), np.uint8)
    a[0, 0] = 255  # white corner at top-left as stored
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90° clockwise to display
    Image.fromarray(a).save(tmp_path / "r.jpg", exif=exif.tobytes(), quality=100)
    out = load_image(tmp_path / "r.jpg")
    assert out.shape == (8, 4, 3)
    # the corner went top-right
    assert out[0, -1].mean() > 0.8
    assert out[0, 0].mean() < 0.2


@pytest.mark.parametrize("dtype,scale", [(np.uint8, 255), (np.uint16, 65535)])
def test_arrays(dtype, scale):
    a = RNG.integers(0, scale + 1, (3, 4, 3)).astype(dtype)
    np.testing.assert_allclose(load_image(a), a / scale)
    np.testing.assert_allclose(load_image(a[..., 0])[..., 2], a[..., 0] / scale)
    np.testing.assert_allclose(load_image(a[..., :1])[..., 1], a[..., 0] / scale)
    rgba = np.concatenate([a, np.zeros((3, 4, 1), dtype)], axis=2)
    np.testing.assert_allclose(load_image(rgba), 1.0)
    f = a / scale
    np.testing.assert_allclose(load_image(f.astype(np.float32)), f, atol=1e-6)


# --- bad inputs ----------------------------------------------------------------------------------------


def test_missing_directory_empty_text(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_image(tmp_path / "nope.png")
    with pytest.raises(InputError, match="is a directory"):
        load_image(tmp_path)
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        load_image(tmp_path / "empty.png")
    (tmp_path / "text.png").write_text("hello, I am not a picture\n")
    with pytest.raises(InputError, match="not an image"):
        load_image(tmp_path / "text.png")


@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
@pytest.mark.parametrize("lenient_global", [False, True])
def test_truncated_file(tmp_path, fmt, lenient_global, monkeypatch):
    from PIL import ImageFile

    monkeypatch.setattr(ImageFile, "LOAD_TRUNCATED_IMAGES", lenient_global)  # someone else's setting
    buf = io.BytesIO()
    Image.fromarray(RNG.integers(0, 256, (64, 64, 3), dtype=np.uint8)).save(buf, fmt)
    data = buf.getvalue()
    p = tmp_path / f"t.{fmt.lower()}"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"truncated|damaged"):
        load_image(p)
    assert ImageFile.LOAD_TRUNCATED_IMAGES is lenient_global


def test_truncated_16bit_colour_png(tmp_path):
    _png16(tmp_path / "c.png", RNG.integers(0, 65536, (32, 32, 3)).astype(np.uint16))
    data = (tmp_path / "c.png").read_bytes()
    (tmp_path / "t.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"truncated|damaged"):
        load_image(tmp_path / "t.png")


def test_pixel_limit_and_override(tmp_path, monkeypatch):
    Image.fromarray(np.zeros((100, 100, 3), np.uint8)).save(tmp_path / "big.png")
    with pytest.raises(InputError, match=r"image is 0\.01 megapixels, above the limit of 0\.005; .*--allow-huge"):
        load_image(tmp_path / "big.png", max_pixels=5000)
    assert load_image(tmp_path / "big.png", max_pixels=5000, allow_huge=True).shape == (100, 100, 3)
    with pytest.raises(InputError, match="megapixels"):
        load_image(np.zeros((100, 100), np.uint8), max_pixels=5000)
    # Pillow's own guard (here set absurdly low) neither warns nor raises: ours decides
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_image(tmp_path / "big.png").shape == (100, 100, 3)
    assert Image.MAX_IMAGE_PIXELS == 100
    assert DEFAULT_MAX_PIXELS >= 10_000_000


@pytest.mark.parametrize("bad,match", [
    (np.zeros((3, 4, 2)), "shape"),
    (np.zeros((0, 4, 3)), "shape"),
    (np.zeros((3, 4, 3), np.int32), "dtype"),
    (np.full((3, 4, 3), 255.0), r"\[0, 1\]"),
    (np.full((3, 4, 3), np.nan), "NaN"),
])
def test_bad_arrays(bad, match):
    with pytest.raises(InputError, match=match):
        load_image(bad)


def test_bad_parameters():
    with pytest.raises(ParameterError):
        load_image(12)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        load_image(np.zeros((2, 2)), max_pixels=0)


# --- helpers -----------------------------------------------------------------------------------------


def test_darkness_weights():
    rgb = np.array([[[1, 1, 1], [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]], float)
    np.testing.assert_allclose(darkness(rgb)[0], [0, 1, 1 - 0.299, 1 - 0.587, 1 - 0.114], atol=1e-12)


def test_downscale_to():
    a = RNG.random((60, 90, 3))
    assert downscale_to(a, 60 * 90) is a
    b = downscale_to(a, 1500)
    assert b.shape[0] * b.shape[1] <= 1500
    assert b.shape[0] * b.shape[1] > 1200
    assert abs(b.shape[1] / b.shape[0] - 1.5) < 0.1
    # flat colour stays that colour
    flat = np.full((50, 50, 3), 0.3)
    np.testing.assert_allclose(downscale_to(flat, 100), 0.3, atol=1e-9)
