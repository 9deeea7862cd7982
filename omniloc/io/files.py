"""Read and write RGB-D frames: ``rgb.png``, ``depth.png`` / ``depth.npy`` and ``camera.json``.

Formats (docs/conventions.md): RGB is an 8-bit PNG in RGB order, H x W x 3 uint8 in
memory. Depth is float32 metres in ``.npy`` or a 16-bit PNG in depth units
(``depth_scale`` metres per unit, 0.001 = millimetres, 0 = invalid), as
RealSense tools write it. ``camera.json`` holds width, height and K (required),
depth_scale, distortion, the mount T_robot_camera and, when the pose is known,
T_world_camera (optional).

Readers accept files made by other tools (RGBA, grey or palette PNGs are
converted to RGB; uint16 ``.npy`` depth is scaled) and raise
:class:`ImageFileError` (a ValueError) naming the file and what is wrong.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry.camera import Camera
from ..geometry.distortion import NO_DISTORTION, check_coefficients
from ..validate import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE
from .output import atomic_path, check_output, write_text

__all__ = [
    "ImageFileError",
    "write_rgb",
    "read_rgb",
    "write_depth",
    "read_depth",
    "write_camera_json",
    "read_camera_json",
    "read_frame_files",
]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: zlib level of the PNGs written here: 1 writes a 16-bit depth image in about a fifth of the time
#: of Pillow's default 6 and an RGB frame in two thirds, for files about 5-10 % larger (a recorded
#: sequence writes two PNGs a frame); any level decodes to the same pixels.
PNG_COMPRESS_LEVEL = 1
_CAMERA_KEYS = {"width", "height", "K", "depth_scale", "distortion", "T_robot_camera", "T_world_camera"}


class ImageFileError(InputError):
    """An image or camera file is missing, unreadable or not in the expected format."""


def _existing(path) -> Path:
    p = Path(path)
    if not p.is_file():
        raise ImageFileError(f"{p}: no such file")
    return p


def _png_header(path: Path) -> tuple[int, int] | None:
    """(bit depth, colour type) from a PNG's IHDR chunk, or None when the file is not a PNG."""
    with open(path, "rb") as f:
        head = f.read(29)
    if not head.startswith(_PNG_SIGNATURE):
        return None
    if len(head) < 26 or head[12:16] != b"IHDR":
        raise ImageFileError(f"{path}: corrupt PNG (no IHDR header)")
    return head[24], head[25]


def _check_size(path: Path, width: int, height: int) -> None:
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE or width * height > MAX_IMAGE_PIXELS:
        raise ImageFileError(
            f"{path}: {width} x {height} pixels is beyond the limit of {MAX_IMAGE_SIDE} a side and "
            f"{MAX_IMAGE_PIXELS:,} pixels in all (4096 x 4096)"
        )


def _open_image(path: Path):
    """The decoded image; its size is checked against the limits from the header, before decoding."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            # Pillow's decompression-bomb warning becomes its error; the limit below is ours anyway
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as f:
                _check_size(path, *f.size)
                f.load()
                im = f.copy()
    except UnidentifiedImageError:
        raise ImageFileError(f"{path}: not an image file Pillow can read") from None
    except (Image.DecompressionBombWarning, Image.DecompressionBombError):
        raise ImageFileError(f"{path}: image too large to decode safely (limit {MAX_IMAGE_PIXELS:,} pixels)") from None
    except (OSError, SyntaxError, ValueError, EOFError, MemoryError) as exc:
        raise ImageFileError(f"{path}: corrupt or truncated image ({type(exc).__name__}: {exc})") from None
    return im


# --------------------------------------------------------------------------- RGB


def write_rgb(path, rgb) -> None:
    """Write an RGB image as an 8-bit PNG.

    Parameters
    ----------
    path : str or Path
        Output file; must end in ``.png``.
    rgb : array_like (H, W, 3) uint8
        Colour image, RGB order.
    """
    from PIL import Image

    path = Path(path)
    rgb = np.asarray(rgb)
    if path.suffix.lower() != ".png":
        raise ImageFileError(f"{path}: RGB images are written as PNG; use a .png file name")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ImageFileError(f"{path}: expected an H x W x 3 uint8 array, got shape {rgb.shape} dtype {rgb.dtype}")
    check_output(path, str(path))
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(rgb)).save(tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)


def read_rgb(path) -> np.ndarray:
    """Read an 8-bit colour image as (H, W, 3) uint8, RGB order.

    RGBA (alpha dropped), grey and palette images are converted to RGB.

    Raises
    ------
    ImageFileError
        For a missing or unreadable file, or a 16-bit image (colour or grey).
    """
    path = _existing(path)
    header = _png_header(path)
    if header is not None and header[0] == 16:
        kind = "colour" if header[1] in (2, 6) else "grey"
        raise ImageFileError(
            f"{path}: 16-bit {kind} PNG; an RGB image must be 8-bit (is this a depth image?)"
        )
    im = _open_image(path)
    if im.mode in ("I", "I;16", "I;16B", "I;16L", "F"):
        raise ImageFileError(f"{path}: {im.mode} image with more than 8 bits; an RGB image must be 8-bit")
    if im.mode != "RGB":
        im = im.convert("RGB")
    return np.ascontiguousarray(np.asarray(im, dtype=np.uint8))


# --------------------------------------------------------------------------- depth


def write_depth(path, depth_m, depth_scale: float = 0.001) -> None:
    """Write a depth image: ``.png`` as 16-bit depth units, ``.npy`` as float32 metres.

    Parameters
    ----------
    path : str or Path
        Output file, ``.png`` or ``.npy``.
    depth_m : array_like (H, W)
        Planar depth [m]; 0 or non-finite where invalid.
    depth_scale : float
        Metres per unit of the PNG (0.001: millimetres).

    Raises
    ------
    ImageFileError
        For a wrong shape, negative depth, or a depth too large for 16 bits.
    """
    path = Path(path)
    d = np.asarray(depth_m, dtype=np.float64)
    if d.ndim != 2:
        raise ImageFileError(f"{path}: expected an H x W depth array, got shape {d.shape}")
    if not (depth_scale > 0 and math.isfinite(depth_scale)):
        raise ImageFileError(f"{path}: depth_scale must be a positive number, got {depth_scale!r}")
    d = np.where(np.isfinite(d), d, 0.0)
    if np.any(d < 0):
        raise ImageFileError(f"{path}: depth must be >= 0 m, got a minimum of {d.min():g} m")
    suffix = path.suffix.lower()
    if suffix in (".npy", ".png"):
        check_output(path, str(path))
    if suffix == ".npy":
        with atomic_path(path) as tmp:
            np.save(tmp, d.astype(np.float32))
    elif suffix == ".png":
        from PIL import Image

        units = np.rint(d / depth_scale)
        if units.max(initial=0) > 65535:
            raise ImageFileError(
                f"{path}: {d.max():g} m does not fit a 16-bit PNG at depth_scale {depth_scale:g} m "
                f"(at most {65535 * depth_scale:g} m)"
            )
        with atomic_path(path) as tmp:
            Image.fromarray(units.astype(np.uint16)).save(tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    else:
        raise ImageFileError(f"{path}: depth files must end in .png (16-bit) or .npy (float32 metres)")


def read_depth(path, depth_scale: float = 0.001) -> np.ndarray:
    """Read a depth image as (H, W) float32 metres, 0 = invalid.

    Accepts a 16-bit grey PNG in depth units (``depth_scale`` metres each), a
    float ``.npy`` in metres (NaN and inf become 0) or a uint16 ``.npy`` in depth units.

    Raises
    ------
    ImageFileError
        For a missing file, an 8-bit or colour PNG, a wrong shape or dtype, or negative depth.
    """
    path = _existing(path)
    if not (depth_scale > 0 and math.isfinite(depth_scale)):
        raise ImageFileError(f"{path}: depth_scale must be a positive number, got {depth_scale!r}")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        a = _load_npy(path)
        if a.ndim != 2:
            raise ImageFileError(f"{path}: expected an H x W depth array, got shape {a.shape}")
        if a.dtype == np.uint16:
            return (a.astype(np.float64) * depth_scale).astype(np.float32)
        if a.dtype.kind != "f":
            raise ImageFileError(f"{path}: depth .npy must be float metres or uint16 units, got dtype {a.dtype}")
        d = np.where(np.isfinite(a), a, 0.0).astype(np.float32)
        if np.any(d < 0):
            raise ImageFileError(f"{path}: depth must be >= 0 m, got a minimum of {d.min():g} m")
        return d
    header = _png_header(path)
    if header is None:
        raise ImageFileError(f"{path}: depth files must be 16-bit PNG or .npy")
    bits, colour_type = header
    if colour_type != 0:
        raise ImageFileError(f"{path}: depth PNG must be single-channel grey, got PNG colour type {colour_type}")
    if bits != 16:
        raise ImageFileError(f"{path}: {bits}-bit PNG; a depth PNG must be 16-bit (depth units of {depth_scale:g} m)")
    a = np.asarray(_open_image(path))
    if a.ndim != 2:
        raise ImageFileError(f"{path}: expected a single-channel depth image, got shape {a.shape}")
    return (a.astype(np.float64) * depth_scale).astype(np.float32)


def _load_npy(path: Path) -> np.ndarray:
    """A ``.npy`` array, its header (format, shape, size limit) checked before the data is read."""
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            if f.read(6) != b"\x93NUMPY":
                f.seek(0)
                kind = "a zip archive (.npz?)" if f.read(2) == b"PK" else "not a .npy file"
                raise ImageFileError(f"{path}: {kind if path.stat().st_size else 'empty file'}, expected a .npy array")
            f.seek(0)
            version = fmt.read_magic(f)
            read_header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, fortran, dtype = read_header(f)
            if len(shape) == 2:
                _check_size(path, shape[1], shape[0])
            elif int(np.prod(shape, dtype=np.float64)) > MAX_IMAGE_PIXELS:
                raise ImageFileError(f"{path}: array of shape {shape} is beyond the image size limit")
            f.seek(0)
            return fmt.read_array(f, allow_pickle=False)
    except ImageFileError:
        raise
    except (ValueError, OSError, EOFError, SyntaxError, MemoryError) as exc:
        raise ImageFileError(f"{path}: not a readable .npy array ({type(exc).__name__}: {exc})") from None


# --------------------------------------------------------------------------- camera.json


def _matrix(data: dict, key: str, shape, path) -> np.ndarray:
    try:
        m = np.array(data[key], dtype=float)
    except (TypeError, ValueError):
        raise ImageFileError(f"{path}: {key} must be a {shape[0]} x {shape[1]} matrix of numbers") from None
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise ImageFileError(f"{path}: {key} must be a finite {shape[0]} x {shape[1]} matrix, got {data[key]!r}")
    return m


def write_camera_json(path, camera: Camera, T_world_camera=None) -> None:
    """Write ``camera.json`` (docs/conventions.md): intrinsics, depth_scale, distortion, the mount when known.

    Parameters
    ----------
    path : str or Path
        The file to write.
    camera : Camera
        Its ``T_robot_camera`` is written when not None.
    T_world_camera : array_like (4, 4), optional
        Pose of the camera in the world [m], when known (a rendered frame).
    """
    data = {
        "width": camera.width,
        "height": camera.height,
        "K": np.asarray(camera.K).tolist(),
        "depth_scale": camera.depth_scale,
        "distortion": list(camera.distortion),
    }
    if camera.T_robot_camera is not None:
        data["T_robot_camera"] = np.asarray(camera.T_robot_camera).tolist()
    if T_world_camera is not None:
        T = np.asarray(T_world_camera, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ImageFileError(f"{path}: T_world_camera must be a finite 4 x 4 matrix, got shape {T.shape}")
        data["T_world_camera"] = T.tolist()
    write_text(path, json.dumps(data, indent=2) + "\n")


class _NumberError(ValueError):
    pass


def _json_int(text: str) -> int:
    """JSON integers of up to 18 digits: larger ones cannot be a size or a calibration value."""
    if len(text.lstrip("-")) > 18:
        raise _NumberError(f"integer {text[:20]}... with {len(text.lstrip('-'))} digits is out of range")
    return int(text)


def _json_constant(text: str):
    raise _NumberError(f"{text} is not a number JSON allows")


def read_camera_json(path) -> tuple[Camera, np.ndarray | None]:
    """Read ``camera.json``: the Camera and T_world_camera (4 x 4) or None when absent.

    Required keys: width, height, K (what any calibrated camera gives).
    Optional: depth_scale (0.001 m per unit), distortion ``[k1, k2, p1, p2, k3]``
    (zeros), T_robot_camera (the mount; when absent the Camera's
    ``T_robot_camera`` is None and a caller that needs the mount fills it with
    ``Camera.with_mount``, e.g. from the world's ``[camera]``), T_world_camera.

    Raises
    ------
    ImageFileError
        For a missing file, invalid JSON, unknown or missing keys, or bad values.
    """
    path = _existing(path)
    try:
        data = json.loads(path.read_text(), parse_int=_json_int, parse_constant=_json_constant)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ImageFileError(f"{path}: not valid JSON ({exc})") from None
    except (_NumberError, RecursionError) as exc:
        raise ImageFileError(f"{path}: {exc}") from None
    if not isinstance(data, dict):
        raise ImageFileError(f"{path}: expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - _CAMERA_KEYS)
    if unknown:
        raise ImageFileError(f"{path}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(_CAMERA_KEYS))})")
    for key in ("width", "height", "K"):
        if key not in data:
            raise ImageFileError(f"{path}: missing key {key!r}")
    for key in ("width", "height"):
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ImageFileError(f"{path}: {key} must be a positive integer, got {v!r}")
    _check_size(path, data["width"], data["height"])
    scale = data.get("depth_scale", 0.001)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (scale > 0 and math.isfinite(scale)):
        raise ImageFileError(f"{path}: depth_scale must be a positive number, got {scale!r}")
    K = _matrix(data, "K", (3, 3), path)
    T_rc = _matrix(data, "T_robot_camera", (4, 4), path) if data.get("T_robot_camera") is not None else None
    T_wc = _matrix(data, "T_world_camera", (4, 4), path) if data.get("T_world_camera") is not None else None
    distortion = data.get("distortion", NO_DISTORTION)
    try:
        distortion = check_coefficients(distortion, "distortion")
        camera = Camera(width=data["width"], height=data["height"], K=K, T_robot_camera=T_rc,
                        depth_scale=float(scale), distortion=distortion)
    except ValueError as exc:
        raise ImageFileError(f"{path}: {exc}") from None
    return camera, T_wc


def read_frame_files(rgb_path, depth_path, camera_path) -> tuple[np.ndarray, np.ndarray, Camera]:
    """Read an RGB-D frame from its three files and check that their sizes agree.

    Returns
    -------
    rgb : ndarray (H, W, 3) uint8
    depth : ndarray (H, W) float32 [m]
    camera : Camera
        From ``camera_path``; its depth_scale is used for a depth PNG.

    Raises
    ------
    ImageFileError
        For any unreadable file, or when the images' sizes differ from each other or from camera.json.
    """
    camera, _ = read_camera_json(camera_path)
    rgb = read_rgb(rgb_path)
    depth = read_depth(depth_path, camera.depth_scale)
    if rgb.shape[:2] != depth.shape:
        raise ImageFileError(
            f"{rgb_path} is {rgb.shape[1]} x {rgb.shape[0]} but {depth_path} is {depth.shape[1]} x {depth.shape[0]} "
            "(width x height); the RGB and depth images must have the same size"
        )
    if rgb.shape[:2] != (camera.height, camera.width):
        raise ImageFileError(
            f"{rgb_path} is {rgb.shape[1]} x {rgb.shape[0]} but {camera_path} says {camera.width} x {camera.height}"
        )
    return rgb, depth, camera
