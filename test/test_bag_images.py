"""Every image a ROS camera publishes -> RGB (muc_ros.bag.images), checked against colours whose bytes
are written here by hand from the formats' definitions (BT.601 limited-range YUV, Bayer mosaics)."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from muc_ros.bag.images import (SUPPORTED_ENCODINGS, compressed_to_msg, image_from_msg, image_to_msg)
from muc_ros.geometry.types import InvalidInput

STORE = get_typestore(Stores.ROS2_JAZZY)
Image = STORE.types["sensor_msgs/msg/Image"]
CompressedImage = STORE.types["sensor_msgs/msg/CompressedImage"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
H, W = 4, 6
RED, GREEN = (255, 0, 0), (0, 255, 0)
# BT.601 limited range: red = (Y 81, U 90, V 240), green = (Y 145, U 54, V 34)
YUV = {RED: (81, 90, 240), GREEN: (145, 54, 34)}


def _msg(encoding: str, rows: np.ndarray, pad: int = 0, bigendian: int = 0):
    rows = np.asarray(rows, np.uint8)
    padded = np.concatenate([rows, np.full((rows.shape[0], pad), 7, np.uint8)], 1) if pad else rows
    return Image(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="cam0_optical_frame"), height=H, width=W,
                 encoding=encoding, is_bigendian=bigendian, step=padded.shape[1], data=padded.reshape(-1))


def _yuv_rows(order: str, colour) -> np.ndarray:
    y, u, v = YUV[colour]
    quad = {"yuyv": [y, u, y, v], "uyvy": [u, y, v, y]}[order]
    return np.tile(np.array(quad, np.uint8), (H, W // 2))


def _nv_rows(colour, swap: bool) -> np.ndarray:
    y, u, v = YUV[colour]
    chroma = [v, u] if swap else [u, v]
    return np.concatenate([np.full((H, W), y, np.uint8), np.tile(np.array(chroma, np.uint8), (H // 2, W // 2))])


def _bayer(pattern: str, colour, depth: int = 8) -> np.ndarray:
    """A mosaic of `colour`: each site keeps its channel (pattern 'rggb' = R G on even rows, G B on odd)."""
    value = {"r": colour[0], "g": colour[1], "b": colour[2]}
    scale = 257 if depth == 16 else 1
    tile = np.array([[value[pattern[0]], value[pattern[1]]], [value[pattern[2]], value[pattern[3]]]]) * scale
    return np.tile(tile, (H // 2, W // 2)).astype(np.uint16 if depth == 16 else np.uint8)


def _close(rgb: np.ndarray, colour, tol: int = 3) -> None:
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert np.abs(rgb[1:-1, 1:-1].astype(int) - colour).max() <= tol, rgb[1:-1, 1:-1].reshape(-1, 3)[:3]


@pytest.mark.parametrize("encoding, rows", [
    ("yuv422_yuy2", _yuv_rows("yuyv", RED)), ("yuyv", _yuv_rows("yuyv", RED)),
    ("uyvy", _yuv_rows("uyvy", RED)), ("yuv422", _yuv_rows("uyvy", RED)),
    ("nv12", _nv_rows(RED, swap=False)), ("nv21", _nv_rows(RED, swap=True)),
])
def test_yuv_formats(encoding, rows) -> None:
    _close(image_from_msg(_msg(encoding, rows, pad=4)), RED)
    if encoding in ("yuv422_yuy2", "nv12"):  # U and V are not swapped: green differs from red in both
        green = _yuv_rows("yuyv", GREEN) if encoding == "yuv422_yuy2" else _nv_rows(GREEN, swap=False)
        _close(image_from_msg(_msg(encoding, green)), GREEN)


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
@pytest.mark.parametrize("depth", [8, 16])
def test_bayer_patterns(pattern: str, depth: int) -> None:
    for colour in (RED, (0, 0, 255)):  # red and blue sites differ in every pattern
        mosaic = _bayer(pattern, colour, depth)
        rows = mosaic.view(np.uint8).reshape(H, -1)
        _close(image_from_msg(_msg(f"bayer_{pattern}{depth}", rows, pad=2)), colour, tol=2)


def test_16_bit_scaling_byte_order_and_alpha() -> None:
    mono16 = np.full((H, W), 0x8000, np.uint16)
    little = _msg("mono16", mono16.astype("<u2").view(np.uint8).reshape(H, -1))
    big = _msg("mono16", mono16.astype(">u2").view(np.uint8).reshape(H, -1), pad=2, bigendian=1)
    for msg in (little, big):
        _close(image_from_msg(msg), (128, 128, 128), tol=1)
    rgb16 = np.tile(np.array([65535, 0, 0], np.uint16), (H, W, 1))
    _close(image_from_msg(_msg("rgb16", rgb16.view(np.uint8).reshape(H, -1))), RED)
    bgra = np.tile(np.array([0, 0, 255, 9], np.uint8), (H, W, 1))
    _close(image_from_msg(_msg("bgra8", bgra.reshape(H, -1), pad=3)), RED, tol=0)
    mono = np.full((H, W), 200, np.uint8)
    _close(image_from_msg(_msg("mono8", mono)), (200, 200, 200), tol=0)


def test_written_encodings_read_back() -> None:
    rows = np.linspace(40, 200, H)[:, None, None] * [1.0, 0.5, 0.2] + [0.0, 60.0, 90.0]
    gradient = np.repeat(rows, W, 1).astype(np.uint8)  # colours change down the image: chroma pairs are equal
    for encoding, tol in (("rgb8", 0), ("bgr8", 0), ("yuv422_yuy2", 3)):
        back = image_from_msg(image_to_msg(5, "f", gradient, encoding))
        assert np.abs(back.astype(int) - gradient).max() <= tol, encoding
    grey = image_from_msg(image_to_msg(5, "f", gradient, "mono8"))
    assert np.ptp(grey[0, 0]) == 0
    with pytest.raises(ValueError, match="can write"):
        image_to_msg(5, "f", gradient, "nv12")


def test_compressed_jpeg_png_and_bad_data() -> None:
    rgb = np.zeros((32, 48, 3), np.uint8)
    rgb[:, :24] = RED
    rgb[:, 24:] = GREEN
    for fmt, tol in (("jpeg", 40), ("png", 0)):
        msg = compressed_to_msg(3, "f", rgb, fmt)
        assert msg.format == f"rgb8; {fmt} compressed bgr8"
        back = image_from_msg(msg)
        assert back.shape == rgb.shape
        assert np.abs(back[4:-4, 4:20].astype(int) - RED).max() <= tol and \
            np.abs(back[4:-4, 28:-4].astype(int) - GREEN).max() <= tol
    broken = CompressedImage(header=msg.header, format="jpeg", data=np.frombuffer(b"\xff\xd8garbage", np.uint8))
    with pytest.raises(InvalidInput, match="format 'jpeg'.*cannot decode") as err:
        image_from_msg(broken)
    assert err.value.reason == "bad_encoding"
    depth = CompressedImage(header=msg.header, format="16UC1; compressedDepth png", data=msg.data)
    with pytest.raises(InvalidInput, match="compressed depth image"):
        image_from_msg(depth)


@pytest.mark.parametrize("encoding", ["32FC1", "16UC1", "8UC3", "yuv420", ""])
def test_unreadable_encodings_name_themselves(encoding: str) -> None:
    with pytest.raises(InvalidInput) as err:
        image_from_msg(_msg(encoding, np.zeros((H, 3 * W), np.uint8)))
    assert err.value.reason == "bad_encoding" and f"encoding '{encoding}'" in str(err.value)
    assert "yuv422_yuy2" in str(err.value)  # and says what can be read


def test_sizes_are_checked() -> None:
    short = _msg("rgb8", np.zeros((H, 3 * W), np.uint8))
    short.data = short.data[:-1]
    with pytest.raises(InvalidInput, match="bytes for 6 x 4 pixels") as err:
        image_from_msg(short)
    assert err.value.reason == "wrong_length"
    odd = _msg("nv12", _nv_rows(RED, swap=False))
    odd.width = 5
    with pytest.raises(InvalidInput, match="even width"):
        image_from_msg(odd)
    assert "yuv422_yuy2" in SUPPORTED_ENCODINGS and "bayer_grbg16" in SUPPORTED_ENCODINGS
