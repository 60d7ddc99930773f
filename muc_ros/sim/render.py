"""Images of a body for synthetic bags: the shaded mesh over a plain studio background.

The mesh is drawn by the body layer's rasteriser (muc_ros.body.render); this module adds what a
synthetic camera image needs around it: the background and per-region colours. Deterministic for
the same inputs. Colours are RGB (the rasteriser only copies the triplets it is given).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from muc_ros.body.render import render_mesh

# RGB, 0..255, of the body regions of muc_ros.body (0 body, 1 left hand, 2 right hand, 3 face).
REGION_COLOURS = np.array([[140, 158, 199], [219, 168, 133], [219, 168, 133], [235, 189, 158]], np.float64)


def background(width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB: a vertical grey-blue gradient with a darker floor band in the lower third."""
    rows = np.linspace(0.0, 1.0, height)[:, None]
    top, bottom = np.array([0.80, 0.84, 0.88]), np.array([0.55, 0.57, 0.60])
    colour = top + (bottom - top) * rows
    colour = np.where(rows > 0.66, colour * 0.85, colour)
    return np.round(np.broadcast_to(colour[:, None, :], (height, width, 3)) * 255).astype(np.uint8)


def face_colours(faces: np.ndarray, vertex_region: Optional[np.ndarray]) -> np.ndarray:
    """(F, 3) RGB 0..255 per face from the region of its first vertex (body colour without regions)."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    if vertex_region is None:
        return np.broadcast_to(REGION_COLOURS[0], (len(faces), 3))
    region = np.clip(np.asarray(vertex_region)[faces[:, 0]], 0, len(REGION_COLOURS) - 1)
    return REGION_COLOURS[region]


def render_view(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, size: Tuple[int, int],
                colours: Optional[np.ndarray] = None) -> np.ndarray:
    """One synthetic camera image of a mesh.

    vertices: (N, 3) metres in the camera's optical frame (x right, y down, z forward); faces (F, 3);
    K: (3, 3) intrinsics of the image, pixels; size: (width, height) pixels; colours: (F, 3) RGB
    0..255 (default: body colour). Returns (H, W, 3) uint8 RGB.
    """
    width, height = int(size[0]), int(size[1])
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    colours = face_colours(faces, None) if colours is None else colours
    return render_mesh(np.asarray(vertices, np.float64), faces, K, (height, width),
                       image=background(width, height), face_colors=colours)
