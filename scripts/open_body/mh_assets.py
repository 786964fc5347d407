"""Readers for the raw MakeHuman (mpfb2, CC0) assets shipped inside the anny wheel.

Everything here is plain numpy + the standard library.  Coordinates are converted from
MakeHuman's native frame (decimetres, Y up, facing +Z, the body's left at +X) to metres by a
plain 0.1 scale, which is already the SMPL axis convention.
"""

from __future__ import annotations

import gzip
import json
import os
from dataclasses import dataclass

import numpy as np

DM_TO_M = 0.1

# Anny's nudity edit of hm08 (re-expressed from anny/models/full_model.py, Apache-2.0):
# drop the 2 x 16 nipple vertices and close each hole with 7 quads.
NIPPLE_VERTICES = np.concatenate([np.arange(1778, 1794), np.arange(8450, 8466)])
NIPPLE_CAPS = np.array(
    [
        [8437, 8438, 8439, 8440],
        [8436, 8437, 8440, 8441],
        [8435, 8436, 8441, 8442],
        [8434, 8435, 8442, 8443],
        [8449, 8434, 8443, 8444],
        [8448, 8449, 8444, 8445],
        [8447, 8448, 8445, 8446],
        [1762, 1771, 1770, 1763],
        [1763, 1770, 1769, 1764],
        [1764, 1769, 1768, 1765],
        [1765, 1768, 1767, 1766],
        [1762, 1777, 1772, 1771],
        [1777, 1776, 1773, 1772],
        [1776, 1775, 1774, 1773],
    ],
    dtype=np.int64,
)


@dataclass
class BaseMesh:
    vertices: np.ndarray  # (19158, 3) metres
    group_faces: dict  # group name -> list of faces (lists of vertex ids)

    def group_vertices(self, name: str) -> np.ndarray:
        return np.unique(np.concatenate([np.asarray(f) for f in self.group_faces[name]]))


class Assets:
    """Paths and loaders for the ``anny/data`` directory of an unpacked anny wheel."""

    def __init__(self, data_dir: str):
        self.data_dir = data_dir
        self.mpfb2 = os.path.join(data_dir, "mpfb2")

    # ------------------------------------------------------------------ mesh
    def load_base_mesh(self) -> BaseMesh:
        verts = []
        groups: dict = {}
        current = "noname"
        with open(os.path.join(self.mpfb2, "3dobjs", "base.obj")) as fh:
            for line in fh:
                if line.startswith("v "):
                    verts.append(line.split()[1:4])
                elif line.startswith("g "):
                    current = line.split()[1]
                elif line.startswith("f "):
                    face = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
                    groups.setdefault(current, []).append(face)
        vertices = np.asarray(verts, dtype=np.float64) * DM_TO_M
        return BaseMesh(vertices=vertices, group_faces=groups)

    def load_mirror(self) -> np.ndarray:
        """hm08.mirror: ``vid mirror_vid side`` per base vertex."""
        table = np.loadtxt(
            os.path.join(self.mpfb2, "mesh_metadata", "hm08.mirror"), dtype=str
        )
        mirror = np.empty(len(table), dtype=np.int64)
        mirror[table[:, 0].astype(np.int64)] = table[:, 1].astype(np.int64)
        return mirror

    # --------------------------------------------------------------- targets
    def load_target(self, relpath: str, n_vertices: int) -> np.ndarray:
        """A ``.target.gz`` as a dense (n_vertices, 3) offset array in metres."""
        with gzip.open(os.path.join(self.mpfb2, "targets", relpath), "rb") as fh:
            text = fh.read().decode("ascii")
        out = np.zeros((n_vertices, 3), dtype=np.float64)
        if text.strip():
            rows = np.fromstring(text, sep=" ").reshape(-1, 4)
            out[rows[:, 0].astype(np.int64)] = rows[:, 1:] * DM_TO_M
        return out

    # ------------------------------------------------------------------- rig
    def load_rig(self, name: str = "default") -> dict:
        with open(os.path.join(self.mpfb2, "rigs", "standard", f"rig.{name}.json")) as fh:
            rig = json.load(fh)
        return rig.get("bones", rig)

    def load_weights(self, name: str = "default") -> dict:
        with open(
            os.path.join(self.mpfb2, "rigs", "standard", f"weights.{name}.json")
        ) as fh:
            return json.load(fh)["weights"]

    # ------------------------------------------------------------- anny data
    def path(self, *parts: str) -> str:
        return os.path.join(self.data_dir, *parts)
