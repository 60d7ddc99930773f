"""Camera images of every kind a ROS camera publishes -> (H, W, 3) uint8 RGB, and back for writing.

Read (`image_from_msg`, any object with the message's attributes, rosbags or rclpy):
- sensor_msgs/Image in the sensor_msgs/image_encodings colour and mono formats: rgb8, bgr8, rgba8,
  bgra8, mono8, the 16-bit rgb16 / bgr16 / rgba16 / bgra16 / mono16, bayer_{rggb,bggr,gbrg,grbg}{8,16}
  and yuv422 (= uyvy) through rosbags-image (its Bayer naming and colour conversions); yuv422_yuy2
  (= yuyv), uyvy, nv12 and nv21 through OpenCV here (rosbags-image has no YUY2 / NV12 / NV21).
  Row padding (`step`) and big-endian 16-bit data are handled here for all of them; 16-bit values
  are scaled to 8 bits over their full range (as cv_bridge does).
- sensor_msgs/CompressedImage in jpeg or png (`format` as image_transport writes it: "jpeg",
  "png", "bgr8; jpeg compressed bgr8", ...), decoded by OpenCV.
Anything else (depth images such as 16UC1 / 32FC1 or compressedDepth, unknown encodings,
truncated data) raises InvalidInput with reason "bad_encoding" or "wrong_length" naming the encoding.

Write (`image_to_msg`, `compressed_to_msg`): rgb8, bgr8, mono8 or yuv422_yuy2 Images and
jpeg / png CompressedImages, for `muc-ros bag from-videos` and the simulator.
"""

from __future__ import annotations

import sys
from types import SimpleNamespace
from typing import Dict, Tuple

import cv2
import numpy as np
from rosbags.image import ImageError, image_to_cvimage

from muc_ros.bag.convert import header, message_type
from muc_ros.geometry.types import InvalidInput

#: encodings rosbags-image decodes -> bytes per pixel
LIBRARY_ENCODINGS: Dict[str, int] = {
    "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1,
    "rgb16": 6, "bgr16": 6, "rgba16": 8, "bgra16": 8, "mono16": 2,
    **{f"bayer_{p}8": 1 for p in ("rggb", "bggr", "gbrg", "grbg")},
    **{f"bayer_{p}16": 2 for p in ("rggb", "bggr", "gbrg", "grbg")},
    "yuv422": 2,
}
#: encodings converted with OpenCV here -> (OpenCV code, bytes per pixel of a row, rows per image row)
YUV_ENCODINGS: Dict[str, Tuple[int, int, float]] = {
    "uyvy": (cv2.COLOR_YUV2RGB_UYVY, 2, 1.0),
    "yuv422_yuy2": (cv2.COLOR_YUV2RGB_YUY2, 2, 1.0),
    "yuyv": (cv2.COLOR_YUV2RGB_YUY2, 2, 1.0),
    "nv12": (cv2.COLOR_YUV2RGB_NV12, 1, 1.5),
    "nv21": (cv2.COLOR_YUV2RGB_NV21, 1, 1.5),
}
SUPPORTED_ENCODINGS = tuple(sorted({*LIBRARY_ENCODINGS, *YUV_ENCODINGS}))
COMPRESSED_FORMATS = ("jpeg", "png")
WRITE_ENCODINGS = ("rgb8", "bgr8", "mono8", "yuv422_yuy2")


def is_compressed(msg) -> bool:
    """True for a sensor_msgs/CompressedImage (it has `format` where an Image has `encoding`)."""
    return hasattr(msg, "format") and not hasattr(msg, "encoding")


def image_from_msg(msg) -> np.ndarray:
    """sensor_msgs/Image or CompressedImage -> (H, W, 3) uint8 RGB (see the module docstring)."""
    return _compressed_from_msg(msg) if is_compressed(msg) else _raw_from_msg(msg)


def _data(msg) -> np.ndarray:
    data = msg.data
    return data.reshape(-1).view(np.uint8) if isinstance(data, np.ndarray) else np.frombuffer(bytes(data), np.uint8)


def _raw_from_msg(msg) -> np.ndarray:
    encoding = str(msg.encoding)
    where = f"Image (frame '{msg.header.frame_id}', encoding '{encoding}')"
    if encoding in YUV_ENCODINGS:
        code, bytes_per_pixel, row_factor = YUV_ENCODINGS[encoding]
    elif encoding in LIBRARY_ENCODINGS:
        code, bytes_per_pixel, row_factor = None, LIBRARY_ENCODINGS[encoding], 1.0
    else:
        raise InvalidInput(f"{where}: encoding '{encoding}' cannot be read as a camera image (readable: "
                           f"{', '.join(SUPPORTED_ENCODINGS)}; or CompressedImage jpeg / png)", "bad_encoding")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise InvalidInput(f"{where}: empty image ({w} x {h})", "wrong_length")
    if code is not None and (w % 2 or (row_factor > 1 and h % 2)):
        raise InvalidInput(f"{where}: {w} x {h} pixels, chroma subsampling needs an even "
                           f"{'width and height' if row_factor > 1 else 'width'}", "wrong_length")
    rows = int(h * row_factor)
    data = _data(msg)
    if step < w * bytes_per_pixel or data.size < rows * step:
        raise InvalidInput(f"{where}: {data.size} bytes for {w} x {h} pixels with step {step} (expected step >= "
                           f"{w * bytes_per_pixel} and {rows * step} bytes)", "wrong_length")
    plane = np.ascontiguousarray(data[: rows * step].reshape(rows, step)[:, : w * bytes_per_pixel])
    if code is not None:
        return cv2.cvtColor(plane.reshape(rows, w, bytes_per_pixel) if bytes_per_pixel > 1 else plane, code)
    if encoding.endswith("16") and bool(msg.is_bigendian) != (sys.byteorder == "big"):
        plane = plane.copy()  # rosbags-image swaps the bytes in place
    view = SimpleNamespace(encoding=encoding, height=h, width=w, is_bigendian=int(msg.is_bigendian), data=plane)
    try:
        rgb = image_to_cvimage(view, "rgb8")
    except (ImageError, cv2.error) as exc:
        raise InvalidInput(f"{where}: cannot convert to rgb8 ({exc})", "bad_encoding") from None
    return np.ascontiguousarray(rgb, dtype=np.uint8)


def _compressed_from_msg(msg) -> np.ndarray:
    fmt = str(msg.format)
    where = f"CompressedImage (frame '{msg.header.frame_id}', format '{fmt}')"
    if "compresseddepth" in fmt.lower().replace(" ", ""):
        raise InvalidInput(f"{where}: a compressed depth image, not a camera image", "bad_encoding")
    data = _data(msg)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise InvalidInput(f"{where}: {data.size} bytes that OpenCV cannot decode (expected "
                           f"{' or '.join(COMPRESSED_FORMATS)})", "bad_encoding")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# --- writing ---------------------------------------------------------------------------------------

def _rgb(pixels: np.ndarray) -> np.ndarray:
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise InvalidInput(f"image: got shape {pixels.shape}, expected (H, W, 3) RGB", "wrong_length")
    return pixels


def image_to_msg(stamp_ns: int, frame_id: str, pixels: np.ndarray, encoding: str = "rgb8"):
    """(H, W, 3) uint8 RGB -> sensor_msgs/Image in `encoding` (one of WRITE_ENCODINGS)."""
    rgb = _rgb(pixels)
    h, w, _ = rgb.shape
    if encoding == "rgb8":
        data = rgb
    elif encoding == "bgr8":
        data = rgb[..., ::-1]
    elif encoding == "mono8":
        data = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    elif encoding == "yuv422_yuy2":
        data = _rgb_to_yuy2(rgb)
    else:
        raise ValueError(f"image encoding '{encoding}': can write {', '.join(WRITE_ENCODINGS)}")
    data = np.ascontiguousarray(data).reshape(h, -1)
    return message_type("sensor_msgs/msg/Image")(header=header(stamp_ns, frame_id), height=h, width=w,
                                                  encoding=encoding, is_bigendian=0, step=data.shape[1],
                                                  data=data.reshape(-1))


def _rgb_to_yuy2(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB, W even -> (H, 2 W) bytes Y0 U Y1 V (BT.601 limited range, chroma averaged per pair)."""
    if rgb.shape[1] % 2:
        raise InvalidInput(f"yuv422_yuy2 needs an even width, got {rgb.shape[1]}", "wrong_length")
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb).astype(np.float32)  # BT.601, full range
    y = 16.0 + ycrcb[..., 0] * (219.0 / 255.0)
    uv = 128.0 + (ycrcb[..., [2, 1]] - 128.0) * (224.0 / 255.0)  # U = Cb, V = Cr
    pairs = uv.reshape(rgb.shape[0], -1, 2, 2).mean(2)  # (H, W/2, [U, V])
    out = np.empty((rgb.shape[0], rgb.shape[1] // 2, 4), np.float32)
    out[..., 0], out[..., 2] = y[:, 0::2], y[:, 1::2]
    out[..., 1], out[..., 3] = pairs[..., 0], pairs[..., 1]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8).reshape(rgb.shape[0], -1)


def compressed_to_msg(stamp_ns: int, frame_id: str, pixels: np.ndarray, fmt: str = "jpeg", quality: int = 90):
    """(H, W, 3) uint8 RGB -> sensor_msgs/CompressedImage (jpeg at `quality`, or png), as image_transport
    names it: format 'rgb8; jpeg compressed bgr8'."""
    if fmt not in COMPRESSED_FORMATS:
        raise ValueError(f"compressed format '{fmt}': expected one of {', '.join(COMPRESSED_FORMATS)}")
    bgr = cv2.cvtColor(_rgb(pixels), cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 3]
    ok, encoded = cv2.imencode("." + ("jpg" if fmt == "jpeg" else "png"), bgr, params)
    if not ok:
        raise InvalidInput(f"could not encode a {bgr.shape[1]} x {bgr.shape[0]} image as {fmt}", "bad_encoding")
    return message_type("sensor_msgs/msg/CompressedImage")(header=header(stamp_ns, frame_id),
                                                            format=f"rgb8; {fmt} compressed bgr8",
                                                            data=encoded.reshape(-1))
