"""Reading any image safely into sRGB floats.

:func:`load_image` accepts a path or an array and always returns an (H, W, 3) float64 sRGB image in
[0, 1]: EXIF orientation applied, transparency composited on white paper, palette, greyscale, CMYK
(through its ICC profile when it has one) and 16-bit images handled (16-bit precision kept for
greyscale PNG/TIFF, 16-bit RGB(A) TIFF via ``tifffile``, and 16-bit RGB(A) PNG). Every failure is an
:class:`~tspbot.errors.InputError` with a message that says what is wrong.
"""

from __future__ import annotations

import contextlib
import io
import os
import stat
import struct
import threading
import warnings
import zlib
from pathlib import Path

import numba
import numpy as np
from PIL import Image, ImageCms, ImageFile, ImageOps, UnidentifiedImageError

from tspbot.errors import InputError, ParameterError

__all__ = ["DEFAULT_MAX_BYTES", "DEFAULT_MAX_PIXELS", "darkness", "downscale_to", "load_image"]

#: Largest image accepted without ``allow_huge=True``: 50 megapixels (~600 MB as float64 RGB).
DEFAULT_MAX_PIXELS = 50_000_000
#: Largest image file read without ``allow_huge=True``.
DEFAULT_MAX_BYTES = 512 * 2**20

_PIL_LOCK = threading.Lock()  # Image.MAX_IMAGE_PIXELS is global state


def _too_big(n: int, limit: int) -> InputError:
    return InputError(f"image is {n / 1e6:.3g} megapixels, above the limit of {limit / 1e6:.3g}; pass "
                      "a smaller image or accept it with --allow-huge (allow_huge=True in Python)")


def darkness(rgb: np.ndarray) -> np.ndarray:
    """Darkness ``1 - (0.299 R + 0.587 G + 0.114 B)`` (PIL's "L" weights) of an sRGB image.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].

    Returns
    -------
    ndarray, shape (H, W)
        In [0, 1]; 1 is black.
    """
    a = np.asarray(rgb, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ParameterError(f"darkness needs an (H, W, 3) image, got shape {a.shape}")
    return np.clip(1.0 - (0.299 * a[..., 0] + 0.587 * a[..., 1] + 0.114 * a[..., 2]), 0.0, 1.0)


def downscale_to(rgb: np.ndarray, max_pixels: int) -> np.ndarray:
    """Shrink an image, keeping its aspect ratio, to at most ``max_pixels`` pixels.

    Averages in linear light (area-weighted, anti-aliased); returns the input unchanged when it is
    already small enough.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    max_pixels : int
        Pixel budget of the result, >= 1.

    Returns
    -------
    ndarray, shape (h, w, 3)
        sRGB in [0, 1], ``h * w <= max_pixels``.
    """
    from skimage.transform import resize

    from tspbot.colour._inkmodel import linear_to_srgb, srgb_to_linear

    if isinstance(max_pixels, bool) or int(max_pixels) != max_pixels or max_pixels < 1:
        raise ParameterError(f"max_pixels must be a positive integer, got {max_pixels!r}")
    a = np.asarray(rgb, dtype=np.float64)
    H, W = a.shape[:2]
    if H * W <= max_pixels:
        return a
    f = np.sqrt(max_pixels / (H * W))
    h, w = max(1, int(H * f)), max(1, int(W * f))
    while h * w > max_pixels:  # int() rounding can leave one row too many
        h, w = (h - 1, w) if h >= w else (h, w - 1)
    lin = resize(srgb_to_linear(a), (h, w, a.shape[2]), order=1, anti_aliasing=True, mode="reflect")
    return linear_to_srgb(lin)


# --- arrays --------------------------------------------------------------------------------------------


def _from_array(a: np.ndarray, max_pixels: int, allow_huge: bool, what: str = "image array") -> np.ndarray:
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)) or 0 in a.shape:
        raise InputError(f"{what} has shape {a.shape}; expected (H, W) grey, (H, W, 3) RGB or "
                         "(H, W, 4) RGBA")
    if not allow_huge and a.shape[0] * a.shape[1] > max_pixels:
        raise _too_big(a.shape[0] * a.shape[1], max_pixels)
    if a.dtype == np.uint8:
        f = a / 255.0
    elif a.dtype == np.uint16:
        f = a / 65535.0
    elif a.dtype == np.bool_:
        f = a.astype(np.float64)
    elif np.issubdtype(a.dtype, np.floating):
        f = a.astype(np.float64)
        if not np.all(np.isfinite(f)):
            raise InputError(f"{what} holds NaN or infinite values")
        if f.min() < -1e-6 or f.max() > 1 + 1e-6:
            raise InputError(f"{what} is float with values in [{f.min():.3g}, {f.max():.3g}]; float "
                             "images must lie in [0, 1] (divide by 255 for 8-bit data)")
        f = np.clip(f, 0.0, 1.0)
    else:
        raise InputError(f"{what} has dtype {a.dtype}; use uint8, uint16 or float in [0, 1]")
    if f.ndim == 2:
        f = np.repeat(f[..., None], 3, axis=2)
    elif f.shape[2] == 4:
        # alpha is coverage of the colour over white paper (straight, not premultiplied alpha)
        alpha = f[..., 3:4]
        f = f[..., :3] * alpha + (1.0 - alpha)
    return np.ascontiguousarray(f, dtype=np.float64)


# --- 16-bit colour PNG (Pillow reduces these to 8 bits) -------------------------------------------------


def _png16_header(data: bytes) -> tuple[int, int, int] | None:
    """(width, height, channels) when ``data`` is a non-interlaced 16-bit RGB/RGBA PNG, else None."""
    if len(data) < 33 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", data[16:29])
    if depth != 16 or ctype not in (2, 6) or interlace != 0:
        return None
    return w, h, 3 if ctype == 2 else 4


@numba.njit(cache=True, nogil=True)
def _png_unfilter(rows: np.ndarray, out: np.ndarray, bpp: int) -> int:
    """Undo the PNG row filters (spec section 9) of ``rows`` (h, 1 + stride) into ``out[1:]``.

    ``out[0]`` is set to the zero row above the image. Returns -1, or the first bad filter type.
    """
    h, stride = rows.shape[0], rows.shape[1] - 1
    out[0, :] = 0
    for y in range(h):
        f = rows[y, 0]
        if f > 4:
            return f
        for i in range(stride):
            x = np.int32(rows[y, i + 1])
            a = np.int32(out[y + 1, i - bpp]) if i >= bpp else 0
            b = np.int32(out[y, i])
            c = np.int32(out[y, i - bpp]) if i >= bpp else 0
            if f == 1:
                x += a
            elif f == 2:
                x += b
            elif f == 3:
                x += (a + b) >> 1
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                x += a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
            out[y + 1, i] = x & 0xFF
    return -1


def _decode_png16(data: bytes, w: int, h: int, ch: int) -> np.ndarray:
    """Decode a 16-bit RGB(A) PNG into uint16 (h, w, ch); raises ValueError when damaged.

    Ancillary chunks (gAMA, iCCP, tRNS) are ignored: the samples are taken as sRGB. Pillow decodes
    these files only to 8 bits and no maintained decoder among our dependencies keeps 16 bits, so
    the row filters are undone here (:func:`_png_unfilter`).
    """
    pos, idat = 8, []
    while pos + 8 <= len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        if pos + 12 + n > len(data):
            raise ValueError("truncated PNG chunk")
        if kind == b"IDAT":
            idat.append(data[pos + 8:pos + 8 + n])
        elif kind == b"IEND":
            break
        pos += 12 + n
    else:
        raise ValueError("PNG file ends before its IEND chunk (truncated)")
    bpp = 2 * ch
    stride = w * bpp
    need = h * (stride + 1)
    try:  # never inflate more than the image holds (a small file can expand without bound)
        raw = np.frombuffer(zlib.decompressobj().decompress(b"".join(idat), need), dtype=np.uint8)
    except zlib.error as exc:
        raise ValueError(f"damaged PNG image data ({exc})") from None
    if raw.size < need:
        raise ValueError("PNG image data is shorter than the image (truncated)")
    out = np.empty((h + 1, stride), dtype=np.uint8)  # row 0: the zero row above the image
    bad = _png_unfilter(raw.reshape(h, stride + 1), out, bpp)
    if bad >= 0:
        raise ValueError(f"bad PNG filter type {bad}")
    b = out[1:].astype(np.uint16).reshape(h, w, ch, 2)
    return (b[..., 0] << 8) | b[..., 1]


# --- files --------------------------------------------------------------------------------------------


def _read_bytes(path: Path, max_bytes: int | None) -> bytes:
    """The file's bytes; only regular files (a FIFO or a device would block or never end)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise InputError(f"image {path} does not exist") from None
    except OSError as exc:
        raise InputError(f"cannot read image {path}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"image {path} is a directory, not an image file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"image {path} is not a regular file (a device, FIFO or socket); "
                         "save the image to a file first")
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(f"image {path} is {st.st_size / 2**20:.0f} MiB, above the limit of "
                         f"{max_bytes / 2**20:.0f} MiB; pass a smaller file or accept it with "
                         "--allow-huge (allow_huge=True in Python)")
    try:
        with open(path, "rb") as fh:
            # Bounded even when the size changes under us (a file still being written).
            data = fh.read(-1 if max_bytes is None else max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read image {path}: {exc.strerror or exc}") from None
    if max_bytes is not None and len(data) > max_bytes:
        raise InputError(f"image {path} grew past {max_bytes / 2**20:.0f} MiB while being read")
    if not data:
        raise InputError(f"image {path} is empty (0 bytes)")
    return data


def _pil_to_rgb(im: Image.Image, name: str) -> np.ndarray:
    """Decoded PIL image (any mode) to float64 sRGB (H, W, 3)."""
    icc = im.info.get("icc_profile")
    if im.mode == "CMYK":
        if icc:
            try:
                src = ImageCms.ImageCmsProfile(io.BytesIO(icc))
                rgb = ImageCms.profileToProfile(im, src, ImageCms.createProfile("sRGB"),
                                                outputMode="RGB")
                return np.asarray(rgb, dtype=np.float64) / 255.0
            except (ImageCms.PyCMSError, OSError, ValueError):
                pass  # a broken profile: fall back to the profile-free conversion below
        # no profile: ink coverages multiply, R = (1 - C)(1 - K) and so on
        cmyk = np.asarray(im, dtype=np.float64) / 255.0
        return (1.0 - cmyk[..., :3]) * (1.0 - cmyk[..., 3:4])
    if im.mode in ("I;16", "I;16L", "I;16B", "I;16N"):
        return _from_array(np.asarray(im).astype(np.uint16), 2**62, True, name)
    if im.mode == "I":  # 32-bit integer greyscale: in practice 16-bit data
        a = np.asarray(im, dtype=np.float64)
        return _from_array(np.clip(a / (65535.0 if a.max() > 255 else 255.0), 0, 1), 2**62, True, name)
    if im.mode == "F":
        a = np.asarray(im, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise InputError(f"image {name} holds NaN or infinite values")
        return _from_array(np.clip(a, 0.0, 1.0), 2**62, True, name)
    if im.mode in ("RGB", "RGBA", "L") and icc and im.mode != "L":
        try:  # e.g. an Adobe RGB or Display P3 photo: bring it into sRGB
            src = ImageCms.ImageCmsProfile(io.BytesIO(icc))
            dst = ImageCms.createProfile("sRGB")
            im = ImageCms.profileToProfile(im, src, dst, outputMode=im.mode)
        except (ImageCms.PyCMSError, OSError, ValueError):
            pass
    has_alpha = im.mode in ("RGBA", "LA", "PA", "RGBa", "La") or "transparency" in im.info
    im = im.convert("RGBA" if has_alpha else "RGB")
    return _from_array(np.asarray(im), 2**62, True, name)


def _orient(a: np.ndarray, orientation: int) -> np.ndarray:
    """Apply an EXIF orientation (1-8) to an (H, W, C) array, as ``ImageOps.exif_transpose`` does."""
    ops = {2: lambda a: a[:, ::-1], 3: lambda a: a[::-1, ::-1], 4: lambda a: a[::-1],
           5: lambda a: a.transpose(1, 0, 2), 6: lambda a: np.rot90(a, -1),
           7: lambda a: a[::-1, ::-1].transpose(1, 0, 2), 8: lambda a: np.rot90(a, 1)}
    return np.ascontiguousarray(ops[orientation](a) if orientation in ops else a)


def _tiff16(data: bytes, name: str) -> np.ndarray | None:
    """16-bit RGB(A) TIFF through tifffile (Pillow would keep 8 bits), else None."""
    import tifffile  # a dependency: without it a 16-bit TIFF would be read at 8 bits, silently

    try:
        with tifffile.TiffFile(io.BytesIO(data)) as tf:
            page = tf.pages[0]
            if page.dtype != np.uint16 or page.samplesperpixel not in (3, 4) or \
                    page.photometric != tifffile.PHOTOMETRIC.RGB:
                return None
            arr = page.asarray()
            orientation = int(page.tags["Orientation"].value) if "Orientation" in page.tags else 1
    except (tifffile.TiffFileError, OSError, ValueError, KeyError, IndexError, TypeError):
        return None  # anything tifffile cannot handle goes to Pillow, which reports it
    return _orient(_from_array(arr, 2**62, True, name), orientation)  # TIFF uses EXIF's values


def load_image(source: str | os.PathLike[str] | np.ndarray, *, max_pixels: int = DEFAULT_MAX_PIXELS,
               allow_huge: bool = False) -> np.ndarray:
    """Read an image file or array as sRGB floats.

    Parameters
    ----------
    source : path or ndarray
        A file Pillow can read (PNG, JPEG, TIFF, BMP, GIF, WebP, ...), or an array of shape (H, W),
        (H, W, 1), (H, W, 3) or (H, W, 4), dtype uint8, uint16 or float in [0, 1].
    max_pixels : int
        Refuse images with more pixels than this (a decompression-bomb guard).
    allow_huge : bool
        Accept any size.

    Returns
    -------
    ndarray, shape (H, W, 3)
        float64 sRGB in [0, 1]; EXIF orientation applied, transparency composited on white paper.

    Raises
    ------
    InputError
        Missing, empty, truncated or damaged file; not an image; a directory; too many pixels.
    """
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, (int, np.integer)) or max_pixels < 1:
        raise ParameterError(f"max_pixels must be a positive integer, got {max_pixels!r}")
    if isinstance(source, np.ndarray):
        return _from_array(source, int(max_pixels), allow_huge)
    if not isinstance(source, (str, os.PathLike)):
        raise ParameterError(f"load_image needs a path or a numpy array, got {type(source).__name__}")
    path = Path(source)
    data = _read_bytes(path, None if allow_huge else DEFAULT_MAX_BYTES)
    name = str(path)
    with _PIL_LOCK, warnings.catch_warnings():
        # Pillow's own bomb guard (a warning, then an error at 2x) gives way to ours, checked on the
        # header before anything is decoded; and a truncated file must fail, whatever the global
        # LOAD_TRUNCATED_IMAGES says. Both are Pillow globals, hence the lock, and restored after.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        saved = Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES
        Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES = None, False
        try:
            return _decode_file(data, name, int(max_pixels), allow_huge)
        finally:
            Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES = saved


def _decode_file(data: bytes, name: str, max_pixels: int, allow_huge: bool) -> np.ndarray:
    try:
        im = Image.open(io.BytesIO(data))
    except UnidentifiedImageError:
        raise InputError(f"{name} is not an image file that can be read (PNG, JPEG, TIFF, BMP, ...)"
                         ) from None
    except (OSError, SyntaxError, ValueError, EOFError, struct.error) as exc:
        raise InputError(f"cannot read image {name}: it is damaged ({exc})") from None
    w, h = im.size
    if w * h == 0:
        raise InputError(f"image {name} has no pixels ({w} x {h})")
    if not allow_huge and w * h > max_pixels:
        raise _too_big(w * h, max_pixels)
    try:
        hdr = _png16_header(data) if im.format == "PNG" else None
        if hdr is not None:
            rgb = _from_array(_decode_png16(data, *hdr), 2**62, True, name)
            try:
                orient = int(im.getexif().get(0x0112, 1))
            except (OSError, ValueError, TypeError, SyntaxError):  # an unreadable EXIF block
                orient = 1
            return _orient(rgb, orient)
        if im.format == "TIFF":
            t16 = _tiff16(data, name)
            if t16 is not None:
                return t16
        im.load()  # force the full decode: a truncated file fails here, not later
        # a broken EXIF block: keep the pixels as stored
        with contextlib.suppress(OSError, ValueError, TypeError, SyntaxError, KeyError):
            im = ImageOps.exif_transpose(im)
        return _pil_to_rgb(im, name)
    except InputError:
        raise
    except (OSError, SyntaxError, ValueError, EOFError, struct.error, zlib.error) as exc:
        raise InputError(f"cannot decode image {name}: the file is truncated or damaged ({exc})") from None
