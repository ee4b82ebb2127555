"""Collision geometry of Gazebo SDF worlds, rasterised onto a navstack grid: an outside check.

Public Gazebo worlds of furnished buildings (the AWS RoboMaker small house and bookstore, for
example) give ground truth the project never trains on. This module reads such a world and
says, cell by cell, what a round robot would really hit (DESIGN.md 4):

- :func:`load_world` parses an SDF world: models inline or through
  ``<include><uri>model://NAME</uri><pose>...</pose></include>`` (resolved against a list of
  model directories, ``model.config`` naming the SDF file), nested models, and the pose chain
  model -> link -> collision. Each ``<collision>``'s geometry (box, cylinder, sphere, plane,
  mesh: COLLADA ``.dae`` or STL, with ``<scale>``) becomes world-frame triangles. Ground planes
  are skipped. ``<static>`` is recorded, not simulated: every model stands at the pose the
  file gives it (a dynamic model would settle under gravity in Gazebo; these ones rest on the
  floor already).
- :func:`collision_cells` rasterises them onto a :class:`~navstack.grid.GridInfo`:
  ``collidable`` (cells whose area meets a collision solid within the body's height band),
  ``laser_visible`` (cells meeting the solids' cross-section at the laser height) and
  ``hidden`` (collidable, not laser-visible: what a 2D laser map cannot show).
- :func:`truth_labels` turns the collidable cells into ground-truth labels with the same
  wavefront as :func:`sims.ground_truth.collision_labels`, seeded from a free point.
- :func:`rebuild_world` rebuilds the world as a navstack :class:`~sims.world.World` on a grid
  (:func:`rebuild_grid`), so that navstack's own laser mapping can map it: the laser-height
  cross-sections as convex parts the laser sees (:func:`convex_pieces`, a sweep
  decomposition; open or cancelled pieces of a section as thin strips), the rest of the
  collidable cells as cell rectangles above or below the laser. Its
  ``sims.ground_truth`` equals :func:`collision_cells`' collidable mask
  (:func:`rebuild_agreement` checks it).

Rasterisation is exact for the triangles (no sampling). A triangle clipped to the slab
``z_lo <= z <= z_hi`` is a convex polygon, and so is its projection onto the floor; a cell
is marked when its square meets that polygon, decided by the separating-axis test over the
cell's two axes, the three projected triangle edges and the slab cut line. As in
:func:`sims.geometry.rasterize`, touching is not intersecting (the overlap must exceed a
micrometre). A mesh is a surface, so the interior of a solid is added from its cross-section
at the laser height: segments where the triangles cross that plane are chained into loops
(end points within a micrometre are one point; loose ends at most ``MAX_GAP`` = 0.3 m apart
are joined, closing a wall's missing end face at a door), and the loops that close (every end
point shared by an even number of segments) are filled by the even-odd rule at the cell
centres. A cell meets a closed solid within the band exactly
when it meets the solid's surface within the band or lies inside its cross-section at some
height of the band, so this is exact for closed (watertight) meshes; the interior of a mesh
that does not close at the laser height is not filled (its surface cells still are), and
:attr:`CollisionCells.open_sections` counts such collisions. Primitives are meshed
conservatively: a box exactly, a cylinder as the circumscribed prism with
``cylinder_segments`` sides, a sphere as a circumscribed polyhedron; at 32 sides the outline
is at most 0.5 % of the radius outside the true circle.

The floor: geometry counts only where it rises more than ``ground_clearance`` (default 2 cm)
above the bottom of the body band, so a floor slab whose top is at z = 0 (the AWS bookstore's
is at 1.3 cm) and a rug lying on it are not obstacles, as a ground plane is not.

Mesh files are found as Gazebo finds them (``model://`` in the model directories, ``file://``
relative to the search roots); a path that exists only with other letter case (the bookstore's
Spotlight mesh, authored on a case-insensitive file system) is accepted and listed in
:attr:`GazeboWorld.notes`. Errors (a missing model or mesh, a broken XML, COLLADA or STL file,
an unsupported construct) are one-line ScenarioError messages naming the
file.
"""

from __future__ import annotations

import math
import os
import re
import struct
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.ndimage as ndi
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from navstack.errors import ScenarioError
from navstack.grid import GridInfo
from sims.geometry import Part, rasterize
from sims.ground_truth import reachable_from, wavefront_labels
from sims.world import Item, World

#: Height of the robot's laser (DESIGN.md 4) and its body band, metres.
LASER_HEIGHT = 0.30
BODY_BAND = (0.0, 1.1)
#: Geometry must rise this far above the band's bottom to count (floors, rugs).
GROUND_CLEARANCE = 0.02
#: Loose ends of a cross-section at most this far apart are joined (a missing end face).
MAX_GAP = 0.3

_TOUCH = 1e-6  # metres of overlap that still count as touching, not intersecting
_CHUNK = 1 << 21  # (polygon, cell) pairs tested at once


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class Collision:
    """One ``<collision>`` of a world: its triangles in the world frame, metres."""

    name: str  #: scoped name, ``model::link::collision`` (nested models joined by ``::``)
    geometry: str  #: box, cylinder, sphere, plane or mesh
    triangles: np.ndarray  #: (N, 3, 3) float64 vertices
    static: bool  #: the model is ``<static>`` (recorded only; nothing is simulated)
    source: str  #: the file the geometry came from: the SDF, or the mesh file


@dataclass
class GazeboWorld:
    """The collision geometry of an SDF world."""

    path: Path
    collisions: list[Collision]
    skipped: list[str] = field(default_factory=list)  #: ``name: why`` (ground planes, ...)
    notes: list[str] = field(default_factory=list)  #: files found only by ignoring case

    def triangles(self) -> np.ndarray:
        """(N, 3, 3) all collision triangles in the world frame."""
        if not self.collisions:
            return np.zeros((0, 3, 3))
        return np.concatenate([c.triangles for c in self.collisions])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min xyz, max xyz) of all collision geometry."""
        t = self.triangles().reshape(-1, 3)
        return t.min(axis=0), t.max(axis=0)


@dataclass(frozen=True)
class CollisionCells:
    """Per-cell (rows, cols) bool masks of one world on one grid."""

    collidable: np.ndarray  #: area meets a collision solid within the body band
    laser_visible: np.ndarray  #: area meets a solid's cross-section at the laser height
    laser_outline: np.ndarray  #: area meets a surface at the laser height (what a laser hits)
    open_sections: tuple[str, ...] = ()  #: collisions whose laser cross-section did not close

    @property
    def hidden(self) -> np.ndarray:
        """Collidable cells the laser cannot see."""
        return self.collidable & ~self.laser_visible


# --------------------------------------------------------------------------- transforms


def pose_matrix(
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.0,
    roll: float = 0.0,
    pitch: float = 0.0,
    yaw: float = 0.0,
) -> np.ndarray:
    """(4, 4) homogeneous transform of an SDF pose: translation, then extrinsic roll, pitch,
    yaw about the fixed x, y, z axes (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    m[:3, 3] = (x, y, z)
    return m


def _quat_matrix(x: float, y: float, z: float, qx: float, qy: float, qz: float, qw: float):
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) or 1.0
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    m[:3, 3] = (x, y, z)
    return m


def _axis_angle(axis: Sequence[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(a)
    m = np.eye(4)
    if n == 0.0:
        return m
    x, y, z = a / n
    c, s = math.cos(angle), math.sin(angle)
    t = 1 - c
    m[:3, :3] = [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
    return m


def _apply(m: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N, 3, 3) triangles moved by the (4, 4) transform ``m``."""
    return tri @ m[:3, :3].T + m[:3, 3]


# --------------------------------------------------------------------------- XML helpers


def _parse_xml(path: Path, what: str) -> ET.Element:
    """The root of an XML file, namespaces stripped; a one-line ScenarioError otherwise."""
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: {what} not found") from None
    except ET.ParseError as e:
        line, col = e.position
        msg = str(e).split(":")[0]
        raise ScenarioError(
            f"{path}: cannot parse {what} (line {line}, column {col + 1}: {msg})"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: cannot read {what} ({e})") from None
    for el in root.iter():
        if isinstance(el.tag, str) and "}" in el.tag:
            el.tag = el.tag.rsplit("}", 1)[1]
    return root


def _floats(text: str | None, path: Path, what: str, n: int | None = None) -> list[float]:
    try:
        vals = [float(v) for v in (text or "").split()]
    except ValueError:
        raise ScenarioError(f"{path}: {what} must be numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise ScenarioError(f"{path}: {what} must be {n} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise ScenarioError(f"{path}: {what} must be finite numbers, got {text!r}")
    return vals


def _bool(text: str | None) -> bool:
    return (text or "").strip().lower() in ("1", "true")


# --------------------------------------------------------------------------- primitives


def box_triangles(size: Sequence[float]) -> np.ndarray:
    """(12, 3, 3) triangles of a box of ``size`` (x, y, z) centred at the origin."""
    hx, hy, hz = (abs(float(s)) / 2.0 for s in size)
    v = np.array(
        [[sx * hx, sy * hy, sz * hz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
    )
    faces = [
        (0, 2, 1), (1, 2, 3), (4, 5, 6), (5, 7, 6),  # -z, +z
        (0, 1, 4), (1, 5, 4), (2, 6, 3), (3, 6, 7),  # -y, +y
        (0, 4, 2), (2, 4, 6), (1, 3, 5), (3, 7, 5),  # -x, +x
    ]  # fmt: skip
    return v[np.array(faces)]


def cylinder_triangles(radius: float, length: float, segments: int = 32) -> np.ndarray:
    """Triangles of the prism circumscribing a cylinder along z, centred at the origin."""
    r = float(radius) / math.cos(math.pi / segments)
    a = np.arange(segments) * (2.0 * math.pi / segments)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    h = float(length) / 2.0
    lo = np.column_stack([ring, np.full(segments, -h)])
    hi = np.column_stack([ring, np.full(segments, h)])
    nxt = np.roll(np.arange(segments), -1)
    i = np.arange(segments)
    side = np.concatenate(
        [np.stack([lo[i], lo[nxt], hi[i]], 1), np.stack([lo[nxt], hi[nxt], hi[i]], 1)]
    )
    cb, ct = np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h])
    bottom = np.stack([np.broadcast_to(cb, lo.shape), lo[nxt], lo[i]], 1)
    top = np.stack([np.broadcast_to(ct, hi.shape), hi[i], hi[nxt]], 1)
    return np.concatenate([side, bottom, top])


def sphere_triangles(radius: float, segments: int = 32) -> np.ndarray:
    """Triangles of a latitude-longitude polyhedron scaled to circumscribe a sphere."""
    stacks = max(segments // 2, 2)
    th = np.linspace(0.0, math.pi, stacks + 1)
    ph = np.arange(segments) * (2.0 * math.pi / segments)
    pts = np.stack(
        [
            np.outer(np.sin(th), np.cos(ph)),
            np.outer(np.sin(th), np.sin(ph)),
            np.outer(np.cos(th), np.ones_like(ph)),
        ],
        axis=-1,
    )
    tris = []
    for k in range(stacks):
        for j in range(segments):
            j1 = (j + 1) % segments
            a, b, c, d = pts[k, j], pts[k, j1], pts[k + 1, j], pts[k + 1, j1]
            if k > 0:
                tris.append((a, c, b))
            if k < stacks - 1:
                tris.append((b, c, d))
    t = np.array(tris)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    dist = np.abs(np.einsum("ij,ij->i", n, t[:, 0])) / np.linalg.norm(n, axis=1)
    return t * (float(radius) / dist.min())


# --------------------------------------------------------------------------- meshes


def load_mesh(path: str | os.PathLike[str]) -> np.ndarray:
    """(N, 3, 3) triangles of a mesh file in metres, z up: COLLADA (.dae) or STL (.stl)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".dae":
        return load_collada(path)
    if ext == ".stl":
        return load_stl(path)
    raise ScenarioError(f"{path}: unsupported mesh format {path.suffix!r} (expected .dae or .stl)")


def load_stl(path: str | os.PathLike[str]) -> np.ndarray:
    """(N, 3, 3) triangles of a binary or ASCII STL file (units taken as metres)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: mesh file not found") from None
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read mesh ({e})") from None
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(
                data, dtype=np.dtype([("f", "<f4", (12,)), ("a", "<u2")]), count=n, offset=84
            )
            return rec["f"][:, 3:].astype(np.float64).reshape(n, 3, 3)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        text = ""
    if not text.lstrip().lower().startswith("solid"):
        raise ScenarioError(f"{path}: not an STL file (neither binary nor ASCII 'solid')")
    nums = re.findall(r"^\s*vertex\s+(\S+)\s+(\S+)\s+(\S+)", text, flags=re.MULTILINE)
    try:
        v = np.array(nums, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        raise ScenarioError(f"{path}: ASCII STL has a vertex that is not 3 numbers") from None
    if len(v) % 3:
        raise ScenarioError(f"{path}: ASCII STL has {len(v)} vertices, not a multiple of 3")
    return v.reshape(-1, 3, 3)


class _Collada:
    """Triangles of a COLLADA document: geometries placed by the visual scene's nodes."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.root = _parse_xml(path, "COLLADA file")
        if self.root.tag != "COLLADA":
            raise ScenarioError(f"{path}: not a COLLADA file (root element <{self.root.tag}>)")
        # ids are keyed by element too: exporters reuse one id for a scene and its node
        self.ids: dict[tuple[str, str], ET.Element] = {}
        for el in self.root.iter():
            if el.get("id"):
                self.ids.setdefault((el.tag, el.get("id")), el)
        self.cache: dict[str, np.ndarray] = {}

    def fail(self, what: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {what}")

    def ref(self, url: str | None, tag: str) -> ET.Element:
        el = self.ids.get((tag, (url or "").lstrip("#")))
        if el is None:
            raise self.fail(f"<{tag}> {url!r} is referenced but not defined")
        return el

    def up_and_unit(self) -> np.ndarray:
        asset = self.root.find("asset")
        meter, up = 1.0, "Z_UP"
        if asset is not None:
            unit = asset.find("unit")
            if unit is not None and unit.get("meter") is not None:
                meter = _floats(unit.get("meter"), self.path, "<unit meter>", 1)[0]
            up = (asset.findtext("up_axis") or "Z_UP").strip().upper()
        m = np.diag([meter, meter, meter, 1.0])
        if up == "Y_UP":  # as Gazebo: +90 degrees about x takes y up to z up
            return _axis_angle((1, 0, 0), math.pi / 2) @ m
        if up == "X_UP":
            return _axis_angle((0, 1, 0), -math.pi / 2) @ m
        if up != "Z_UP":
            raise self.fail(f"<up_axis> must be X_UP, Y_UP or Z_UP, got {up!r}")
        return m

    def source(self, el: ET.Element) -> np.ndarray:
        arr = el.find("float_array")
        if arr is None:
            raise self.fail(f"<source id={el.get('id')!r}> has no <float_array>")
        vals = np.array(_floats(arr.text, self.path, f"<float_array id={arr.get('id')!r}>"))
        acc = el.find("technique_common/accessor")
        stride = int(acc.get("stride", 1)) if acc is not None else 3
        offset = int(acc.get("offset", 0)) if acc is not None else 0
        count = (
            int(acc.get("count", (len(vals) - offset) // stride))
            if acc is not None
            else len(vals) // 3
        )
        if stride < 3 or offset + count * stride > len(vals):
            raise self.fail(f"<source id={el.get('id')!r}>: accessor does not fit its float_array")
        return vals[offset : offset + count * stride].reshape(count, stride)[:, :3]

    def positions(self, mesh: ET.Element, prim: ET.Element) -> tuple[np.ndarray, int, int]:
        """(positions, offset of the position index, index stride) of a primitive."""
        inputs = prim.findall("input")
        stride = max((int(i.get("offset", 0)) for i in inputs), default=0) + 1
        for inp in inputs:
            sem = inp.get("semantic")
            if sem == "VERTEX":
                verts = self.ref(inp.get("source"), "vertices")
                for vi in verts.findall("input"):
                    if vi.get("semantic") == "POSITION":
                        return (
                            self.source(self.ref(vi.get("source"), "source")),
                            int(inp.get("offset", 0)),
                            stride,
                        )
                raise self.fail(f"<vertices id={verts.get('id')!r}> has no POSITION input")
            if sem == "POSITION":
                return (
                    self.source(self.ref(inp.get("source"), "source")),
                    int(inp.get("offset", 0)),
                    stride,
                )
        raise self.fail(f"<{prim.tag}> in <mesh> has no VERTEX input")

    def _ints(self, text: str | None, what: str) -> np.ndarray:
        try:
            return np.array((text or "").split(), dtype=np.int64)
        except ValueError:
            raise self.fail(f"{what} must be integers") from None

    def geometry(self, geom: ET.Element) -> np.ndarray:
        gid = geom.get("id", "")
        if gid in self.cache:
            return self.cache[gid]
        mesh = geom.find("mesh")
        out: list[np.ndarray] = []
        if mesh is not None:
            for prim in mesh:
                if prim.tag not in ("triangles", "polylist", "polygons", "tristrips", "trifans"):
                    continue
                pos, off, stride = self.positions(mesh, prim)

                def vidx(
                    p: np.ndarray, prim: ET.Element = prim, stride: int = stride, off: int = off
                ) -> np.ndarray:
                    if len(p) % stride:
                        raise self.fail(
                            f"<{prim.tag}> <p> length {len(p)} is not a multiple of {stride}"
                        )
                    return p.reshape(-1, stride)[:, off]

                faces: list[np.ndarray] = []
                if prim.tag == "triangles":
                    idx = vidx(self._ints(prim.findtext("p"), "<triangles> <p>"))
                    faces.append(idx[: len(idx) // 3 * 3].reshape(-1, 3))
                elif prim.tag == "polylist":
                    idx = vidx(self._ints(prim.findtext("p"), "<polylist> <p>"))
                    vcount = self._ints(prim.findtext("vcount"), "<polylist> <vcount>")
                    if vcount.sum() != len(idx):
                        raise self.fail(
                            f"<polylist> vcount sums to {vcount.sum()}, <p> has {len(idx)}"
                        )
                    faces.append(_fan(idx, vcount))
                else:
                    for p in [*prim.findall("p"), *prim.findall("ph/p")]:
                        idx = vidx(self._ints(p.text, f"<{prim.tag}> <p>"))
                        if prim.tag == "tristrips":
                            k = np.arange(max(len(idx) - 2, 0))
                            faces.append(np.stack([idx[k], idx[k + 1], idx[k + 2]], 1))
                        else:
                            faces.append(_fan(idx, np.array([len(idx)])))
                for f in faces:
                    if f.size and (f.min() < 0 or f.max() >= len(pos)):
                        raise self.fail(f"<{prim.tag}> index out of range ({len(pos)} positions)")
                    out.append(pos[f])
        tri = np.concatenate(out) if out else np.zeros((0, 3, 3))
        self.cache[gid] = tri
        return tri

    def node_matrix(self, node: ET.Element) -> np.ndarray:
        m = np.eye(4)
        for t in node:
            if t.tag == "matrix":
                m = m @ np.array(_floats(t.text, self.path, "<matrix>", 16)).reshape(4, 4)
            elif t.tag == "translate":
                mt = np.eye(4)
                mt[:3, 3] = _floats(t.text, self.path, "<translate>", 3)
                m = m @ mt
            elif t.tag == "rotate":
                x, y, z, deg = _floats(t.text, self.path, "<rotate>", 4)
                m = m @ _axis_angle((x, y, z), math.radians(deg))
            elif t.tag == "scale":
                m = m @ np.diag([*_floats(t.text, self.path, "<scale>", 3), 1.0])
            elif t.tag == "lookat":
                v = np.array(_floats(t.text, self.path, "<lookat>", 9)).reshape(3, 3)
                eye, target, up = v
                z = eye - target
                z /= np.linalg.norm(z) or 1.0
                x = np.cross(up, z)
                x /= np.linalg.norm(x) or 1.0
                ml = np.eye(4)
                ml[:3, :3] = np.column_stack([x, np.cross(z, x), z])
                ml[:3, 3] = eye
                m = m @ ml
            elif t.tag == "skew":
                raise self.fail("<skew> node transforms are not supported")
        return m

    def node(self, node: ET.Element, parent: np.ndarray, depth: int = 0) -> list[np.ndarray]:
        if depth > 64:
            raise self.fail("node hierarchy nests deeper than 64 (a cycle of <instance_node>?)")
        m = parent @ self.node_matrix(node)
        out = []
        for child in node:
            if child.tag == "instance_geometry":
                out.append(_apply(m, self.geometry(self.ref(child.get("url"), "geometry"))))
            elif child.tag == "instance_controller":
                ctrl = self.ref(child.get("url"), "controller")
                skin = ctrl.find("skin")
                if skin is not None:
                    bind = skin.findtext("bind_shape_matrix")
                    b = (
                        np.array(_floats(bind, self.path, "<bind_shape_matrix>", 16)).reshape(4, 4)
                        if bind
                        else np.eye(4)
                    )
                    geom = self.geometry(self.ref(skin.get("source"), "geometry"))
                    out.append(_apply(m @ b, geom))
            elif child.tag == "instance_node":
                out.extend(self.node(self.ref(child.get("url"), "node"), m, depth + 1))
            elif child.tag == "node":
                out.extend(self.node(child, m, depth + 1))
        return out

    def triangles(self) -> np.ndarray:
        top = self.up_and_unit()
        scene = None
        inst = self.root.find("scene/instance_visual_scene")
        if inst is not None:
            scene = self.ref(inst.get("url"), "visual_scene")
        elif (lib := self.root.find("library_visual_scenes")) is not None:
            scene = lib.find("visual_scene")
        if scene is None:  # no scene: every geometry where it is defined
            parts = [self.geometry(g) for g in self.root.iter("geometry")]
            parts = [_apply(top, p) for p in parts]
        else:
            parts = []
            for n in scene.findall("node"):
                parts.extend(self.node(n, top))
        return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


def _fan(idx: np.ndarray, vcount: np.ndarray) -> np.ndarray:
    """Fan triangles (v0, vi, vi+1) of consecutive polygons of ``vcount`` vertices, as
    Gazebo's COLLADA loader triangulates polygons."""
    starts = np.concatenate([[0], np.cumsum(vcount)[:-1]])
    n_tri = np.maximum(vcount - 2, 0)
    if n_tri.sum() == 0:
        return np.zeros((0, 3), dtype=np.int64)
    first = np.repeat(starts, n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    return np.stack([idx[first], idx[first + k], idx[first + k + 1]], axis=1)


def load_collada(path: str | os.PathLike[str]) -> np.ndarray:
    """(N, 3, 3) triangles of a COLLADA file in metres with z up: the visual scene's node
    transforms (matrix, translate, rotate, scale, lookat), ``<asset><unit meter>`` and
    ``<up_axis>`` applied; triangles, polylist, polygons, tristrips and trifans read, polygons
    fan-triangulated as Gazebo does."""
    return _Collada(Path(path)).triangles()


# --------------------------------------------------------------------------- SDF worlds


class _WorldLoader:
    def __init__(
        self,
        world_file: Path,
        model_dirs: Sequence[Path],
        search_roots: Sequence[Path],
        segments: int,
    ) -> None:
        self.world_file = world_file
        self.model_dirs = [Path(d) for d in model_dirs]
        roots = [*search_roots, world_file.parent, *(d.parent for d in self.model_dirs)]
        self.roots = list(dict.fromkeys(Path(r) for r in roots))
        self.segments = segments
        self.meshes: dict[Path, np.ndarray] = {}
        self.collisions: list[Collision] = []
        self.skipped: list[str] = []
        self.notes: list[str] = []

    # ---- files

    def model_dir(self, name: str, where: Path) -> Path:
        for d in self.model_dirs:
            if (d / name).is_dir():
                return d / name
        dirs = ", ".join(str(d) for d in self.model_dirs) or "no model directories given"
        raise ScenarioError(f"{where}: model 'model://{name}' not found in {dirs}")

    def model_sdf(self, mdir: Path) -> Path:
        config = mdir / "model.config"
        if config.is_file():
            root = _parse_xml(config, "model.config")
            names = [s.text.strip() for s in root.findall("sdf") if s.text and s.text.strip()]
            for name in names:
                if (mdir / name).is_file():
                    return mdir / name
            if names:
                raise ScenarioError(f"{config}: names SDF file {names[0]!r}, which is missing")
        if (mdir / "model.sdf").is_file():
            return mdir / "model.sdf"
        raise ScenarioError(f"{mdir}: model directory has no model.config or model.sdf")

    def resolve(self, uri: str, where: Path, model_dir: Path | None) -> Path:
        uri = uri.strip()
        if uri.startswith("model://"):
            name, _, rest = uri[len("model://") :].partition("/")
            mdir = self.model_dir(name, where)
            bases, p = [mdir], Path(rest)
        elif "://" in uri and not uri.startswith("file://"):
            raise ScenarioError(f"{where}: unsupported URI scheme in {uri!r}")
        else:
            p = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
            if p.is_absolute():
                bases, p = [Path(p.anchor)], p.relative_to(p.anchor)
            else:
                bases = [*([model_dir] if model_dir else []), where.parent, *self.roots]
        for base in bases:
            if (base / p).exists():
                return base / p
        # Some worlds were authored on case-insensitive file systems: accept a unique match
        # that differs only in letter case, and say so.
        for base in bases:
            found = _find_casefold(base, p)
            if found is not None:
                self.notes.append(f"{where}: {uri!r} resolved by letter case to {found}")
                return found
        if len(bases) == 1:
            raise ScenarioError(f"{where}: {uri!r}: file {bases[0] / p} not found")
        searched = ", ".join(map(str, bases))
        raise ScenarioError(f"{where}: file {uri!r} not found (searched {searched})")

    # ---- poses

    def pose(self, el: ET.Element, src: Path) -> np.ndarray:
        p = el.find("pose")
        if p is None:
            return np.eye(4)
        frame = (p.get("relative_to") or p.get("frame") or "").strip()
        if frame not in ("", "world", "__model__"):
            raise ScenarioError(f"{src}: <pose relative_to={frame!r}> frames are not supported")
        vals = _floats(p.text, src, f"<pose> of <{el.tag} name={el.get('name')!r}>")
        if (p.get("rotation_format") or "euler_rpy") == "quat_xyzw":
            if len(vals) != 7:
                raise ScenarioError(f"{src}: quaternion <pose> must be 7 numbers, got {p.text!r}")
            return _quat_matrix(*vals)
        if len(vals) != 6:
            raise ScenarioError(
                f"{src}: <pose> must be 6 numbers (x y z roll pitch yaw), got {p.text!r}"
            )
        if _bool(p.get("degrees")):
            vals[3:] = [math.radians(v) for v in vals[3:]]
        return pose_matrix(*vals)

    # ---- structure

    def world(self) -> None:
        root = _parse_xml(self.world_file, "world file")
        world = root.find("world") if root.tag == "sdf" else None
        if world is None:
            raise ScenarioError(f"{self.world_file}: no <sdf><world> element")
        self.children(world, np.eye(4), "", False, self.world_file, None, 0)

    def children(self, el, T, scope, static, src, mdir, depth) -> None:
        for m in el.findall("model"):
            self.model(m, T, scope, static, src, mdir, depth + 1)
        for inc in el.findall("include"):
            self.include(inc, T, scope, static, src, depth + 1)

    def model(self, el, parent, scope, static, src, mdir, depth, *, pose=None, name=None) -> None:
        if depth > 32:
            raise ScenarioError(f"{src}: models nest deeper than 32 (an include cycle?)")
        name = name or el.get("name") or "model"
        scope = f"{scope}::{name}" if scope else name
        T = parent @ (pose if pose is not None else self.pose(el, src))
        static = static or _bool(el.findtext("static"))
        for link in el.findall("link"):
            TL = T @ self.pose(link, src)
            for col in link.findall("collision"):
                cname = f"{scope}::{link.get('name', 'link')}::{col.get('name', 'collision')}"
                self.collision(col, TL @ self.pose(col, src), cname, static, src, mdir)
        self.children(el, T, scope, static, src, mdir, depth)

    def include(self, inc, parent, scope, static, src, depth) -> None:
        uri = (inc.findtext("uri") or "").strip()
        if not uri:
            raise ScenarioError(f"{src}: <include> without a <uri>")
        if uri.startswith("model://"):
            mdir = self.model_dir(uri[len("model://") :].strip("/").split("/")[0], src)
        else:
            mdir = self.resolve(uri, src, None)
            if not mdir.is_dir():
                raise ScenarioError(f"{src}: <include> {uri!r} is not a model directory")
        sdf = self.model_sdf(mdir)
        root = _parse_xml(sdf, "model SDF")
        model = root.find("model") if root.tag == "sdf" else (root if root.tag == "model" else None)
        if model is None:
            raise ScenarioError(f"{sdf}: no <sdf><model> element")
        # An include's pose, name and static override the model's own.
        pose = self.pose(inc, src) if inc.find("pose") is not None else None
        static = static or _bool(inc.findtext("static"))
        name = (inc.findtext("name") or "").strip() or None
        self.model(model, parent, scope, static, sdf, mdir, depth, pose=pose, name=name)

    def collision(self, col, T, name, static, src, mdir) -> None:
        geom = col.find("geometry")
        if geom is None:
            raise ScenarioError(f"{src}: <collision name={col.get('name')!r}> has no <geometry>")
        shape = next(
            (g for g in geom if g.tag in ("box", "cylinder", "sphere", "plane", "mesh")), None
        )
        if shape is None:
            kinds = [g.tag for g in geom if isinstance(g.tag, str)]
            if kinds and kinds != ["empty"]:
                self.skipped.append(f"{name}: unsupported geometry <{kinds[0]}>")
            return
        where = str(src)
        if shape.tag == "box":
            size = _floats(shape.findtext("size"), src, f"{name} <box><size>", 3)
            tri = box_triangles(size)
        elif shape.tag == "cylinder":
            r = _floats(shape.findtext("radius"), src, f"{name} <cylinder><radius>", 1)[0]
            ln = _floats(shape.findtext("length"), src, f"{name} <cylinder><length>", 1)[0]
            tri = cylinder_triangles(r, ln, self.segments)
        elif shape.tag == "sphere":
            r = _floats(shape.findtext("radius"), src, f"{name} <sphere><radius>", 1)[0]
            tri = sphere_triangles(r, self.segments)
        elif shape.tag == "plane":
            normal = np.array(
                _floats(shape.findtext("normal") or "0 0 1", src, f"{name} <plane><normal>", 3)
            )
            n_world = T[:3, :3] @ normal
            n_world /= np.linalg.norm(n_world) or 1.0
            if abs(n_world[2]) > 0.999 and T[2, 3] <= BODY_BAND[0] + GROUND_CLEARANCE:
                self.skipped.append(f"{name}: ground plane")
                return
            size = _floats(shape.findtext("size") or "1 1", src, f"{name} <plane><size>", 2)
            tri = _plane_triangles(normal, size)
        else:
            uri = shape.findtext("uri")
            if not uri or not uri.strip():
                raise ScenarioError(f"{src}: {name} <mesh> has no <uri>")
            path = self.resolve(uri, src, mdir)
            if shape.find("submesh") is not None:
                raise ScenarioError(f"{src}: {name} <mesh><submesh> is not supported")
            if path not in self.meshes:
                self.meshes[path] = load_mesh(path)
            tri = self.meshes[path]
            scale = shape.findtext("scale")
            if scale:
                tri = tri * np.array(_floats(scale, src, f"{name} <mesh><scale>", 3))
            where = str(path)
        self.collisions.append(Collision(name, shape.tag, _apply(T, tri), static, where))


def _find_casefold(base: Path, rel: Path) -> Path | None:
    """``base / rel`` matched component by component ignoring letter case, when unique."""
    cur = base
    for part in rel.parts:
        if (cur / part).exists():
            cur = cur / part
            continue
        try:
            hits = [c for c in cur.iterdir() if c.name.lower() == part.lower()]
        except OSError:
            return None
        if len(hits) != 1:
            return None
        cur = hits[0]
    return cur


def _plane_triangles(normal: np.ndarray, size: Sequence[float]) -> np.ndarray:
    """Two triangles of a finite plane of ``size`` through the origin, facing ``normal``."""
    n = normal / (np.linalg.norm(normal) or 1.0)
    u = np.cross(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a, b = size[0] / 2.0, size[1] / 2.0
    c = [a * u + b * v, -a * u + b * v, -a * u - b * v, a * u - b * v]
    return np.array([[c[0], c[1], c[2]], [c[0], c[2], c[3]]])


def load_world(
    world_file: str | os.PathLike[str],
    model_dirs: Iterable[str | os.PathLike[str]] = (),
    *,
    search_roots: Iterable[str | os.PathLike[str]] = (),
    cylinder_segments: int = 32,
) -> GazeboWorld:
    """The collision geometry of an SDF world file.

    ``model://NAME`` resolves to the first ``model_dirs`` entry holding a folder ``NAME`` (as
    GAZEBO_MODEL_PATH); a relative ``file://`` or plain mesh path to the model's folder, the
    world file's folder, ``search_roots`` (as GAZEBO_RESOURCE_PATH) or a model directory's
    parent. Raises ScenarioError naming the file for a missing model or mesh, a broken XML,
    COLLADA or STL file, or an unsupported construct.
    """
    loader = _WorldLoader(
        Path(world_file),
        [Path(d) for d in model_dirs],
        [Path(r) for r in search_roots],
        int(cylinder_segments),
    )
    loader.world()
    return GazeboWorld(Path(world_file), loader.collisions, loader.skipped, loader.notes)


# --------------------------------------------------------------------------- rasterisation


def _map_xy(tri: np.ndarray, info: GridInfo) -> np.ndarray:
    """(N, 3, 3) world triangles -> same with x, y in the grid's map frame (metres from the
    origin, cells axis-aligned)."""
    out = tri.astype(np.float64, copy=True)
    out[..., :2] = info.world_to_map(tri[..., :2].reshape(-1, 2)).reshape((*tri.shape[:-1], 2))
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-12)


def _slab_polygons(tri: np.ndarray, z_lo: float, z_hi: float):
    """The floor projection of each triangle clipped to ``z_lo <= z <= z_hi``.

    Returns (points (N, 7, 2), valid (N, 7), axes (N, 4, 2)): the candidate vertices of each
    convex polygon (triangle vertices inside the slab, edge crossings of the two planes; the
    polygon is their convex hull) and the unit normals of its possible edge directions (the
    three projected triangle edges and the cut line), for the separating-axis test.
    """
    z = tri[..., 2]
    pts = [tri[:, k, :2] for k in range(3)]
    valid = [(z[:, k] >= z_lo) & (z[:, k] <= z_hi) for k in range(3)]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        za, zb = z[:, a], z[:, b]
        for c in (z_lo, z_hi):
            cross = (za - c) * (zb - c) < 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(cross, (c - za) / (zb - za), 0.0)
            pts.append(tri[:, a, :2] + t[:, None] * (tri[:, b, :2] - tri[:, a, :2]))
            valid.append(cross)
    points = np.stack(pts, axis=1)  # (N, 9, 2); at most 5 valid
    ok = np.stack(valid, axis=1)
    edges = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
    edge_n = _unit(np.stack([edges[..., 1], -edges[..., 0]], axis=-1))
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    cut_n = _unit(normal[:, :2])  # the cut line runs along normal x z
    axes = np.concatenate([edge_n, cut_n[:, None]], axis=1)
    return points, ok, axes


def _fill_polygons(out: np.ndarray, points, valid, axes, res: float) -> None:
    """Mark the cells of ``out`` whose square meets any of the convex polygons."""
    keep = valid.any(axis=1)
    points, valid, axes = points[keep], valid[keep], axes[keep]
    if not len(points):
        return
    h = res / 2.0 - _TOUCH
    big = np.where(valid[..., None], points, np.nan)
    lo = np.nanmin(big, axis=1)
    hi = np.nanmax(big, axis=1)
    proj = np.einsum("nkd,nad->nak", np.nan_to_num(big), axes)  # (N, 4 axes, K points)
    proj = np.where(valid[:, None, :], proj, np.nan)
    pmin, pmax = np.nanmin(proj, axis=2), np.nanmax(proj, axis=2)
    H, W = out.shape
    c0 = np.clip(np.floor((lo[:, 0] - h) / res - 0.5).astype(np.int64) + 1, 0, W)
    c1 = np.clip(np.floor((hi[:, 0] + h) / res - 0.5).astype(np.int64), -1, W - 1)
    r0 = np.clip(np.floor((lo[:, 1] - h) / res - 0.5).astype(np.int64) + 1, 0, H)
    r1 = np.clip(np.floor((hi[:, 1] + h) / res - 0.5).astype(np.int64), -1, H - 1)
    nr, nc = np.maximum(r1 - r0 + 1, 0), np.maximum(c1 - c0 + 1, 0)
    n = nr * nc
    sel = np.flatnonzero(n > 0)
    start = 0
    while start < len(sel):
        # a chunk of polygons with at most _CHUNK candidate cells (at least one polygon)
        cum = np.cumsum(n[sel[start:]])
        stop = start + max(int(np.searchsorted(cum, _CHUNK, side="right")), 1)
        idx_poly = sel[start:stop]
        start = stop
        counts = n[idx_poly]
        idx = np.repeat(idx_poly, counts)
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        r = r0[idx] + local // nc[idx]
        c = c0[idx] + local % nc[idx]
        cx, cy = (c + 0.5) * res, (r + 0.5) * res
        hit = (lo[idx, 0] <= cx + h) & (hi[idx, 0] >= cx - h)
        hit &= (lo[idx, 1] <= cy + h) & (hi[idx, 1] >= cy - h)
        for a in range(axes.shape[1]):
            nx, ny = axes[idx, a, 0], axes[idx, a, 1]
            centre = cx * nx + cy * ny
            ext = h * (np.abs(nx) + np.abs(ny))
            hit &= (pmin[idx, a] <= centre + ext) & (pmax[idx, a] >= centre - ext)
        out[r[hit], c[hit]] = True


def rasterize_slab(tri: np.ndarray, info: GridInfo, z_lo: float, z_hi: float) -> np.ndarray:
    """(rows, cols) bool: cells whose area meets any of the (N, 3, 3) world-frame triangles
    within ``z_lo <= z <= z_hi`` (exact, no sampling; a vertical face marks the cells its
    foot line crosses)."""
    out = np.zeros(info.shape, dtype=bool)
    if len(tri):
        t = _map_xy(np.asarray(tri, dtype=np.float64), info)
        zs = t[..., 2]
        near = (zs.max(axis=1) >= z_lo) & (zs.min(axis=1) <= z_hi)
        _fill_polygons(out, *_slab_polygons(t[near], z_lo, z_hi), info.resolution)
    return out


def section_segments(tri: np.ndarray, height: float) -> np.ndarray:
    """(M, 2, 2) segments where the (N, 3, 3) triangles cross the plane ``z = height``.

    A vertex at ``height`` counts as above it, so the segments of a closed mesh chain into
    closed loops; segments of zero length are dropped.
    """
    above = tri[..., 2] >= height
    n_above = above.sum(axis=1)
    t = tri[(n_above == 1) | (n_above == 2)]
    above = above[(n_above == 1) | (n_above == 2)]
    ends = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        crosses = above[:, a] != above[:, b]
        # the same point for an edge shared by two triangles, whichever way it is walked
        pa, pb = t[:, a], t[:, b]
        order = _lex_less(pb, pa)
        p0 = np.where(order[:, None], pb, pa)
        p1 = np.where(order[:, None], pa, pb)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (height - p0[:, 2]) / (p1[:, 2] - p0[:, 2])
            pt = p0[:, :2] + s[:, None] * (p1[:, :2] - p0[:, :2])  # NaN where not crossing
        ends.append((crosses, pt))
    mask = np.stack([e[0] for e in ends], axis=1)  # exactly two True per row
    pts = np.stack([e[1] for e in ends], axis=1)
    seg = pts[mask].reshape(-1, 2, 2)
    return seg[np.any(seg[:, 0] != seg[:, 1], axis=1)]


def _lex_less(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) bool: row of ``a`` lexicographically before the row of ``b`` (x, then y, then z)."""
    less = np.zeros(len(a), dtype=bool)
    equal = np.ones(len(a), dtype=bool)
    for k in range(a.shape[1]):
        less |= equal & (a[:, k] < b[:, k])
        equal &= a[:, k] == b[:, k]
    return less


def closed_loops(
    seg: np.ndarray, *, tol: float = 1e-6, max_gap: float = 0.3
) -> tuple[np.ndarray, int]:
    """(segments, loose ends): the segments of ``seg`` (M, 2, 2) that chain into closed loops,
    and how many loose chain ends are left.

    End points closer than ``tol`` are one point (rounding and T-junctions). A chain is closed
    when every point on it is shared by an even number of segments. Loose ends are then joined
    in pairs, closest first, by a straight segment when they are at most ``max_gap`` apart: a
    missing end face (a wall at a door opening) is closed, a lone sheet is not filled.
    """
    closed, _, loose = split_loops(seg, tol=tol, max_gap=max_gap)
    return closed, loose


def split_loops(
    seg: np.ndarray, *, tol: float = 1e-6, max_gap: float = 0.3, snap: bool = False
) -> tuple[np.ndarray, np.ndarray, int]:
    """(closed, open, loose ends): :func:`closed_loops`' closed segments (joins included), the
    segments of ``seg`` left on open chains (joins not included: a sheet, a surface without
    volume) and the number of loose ends. ``snap``: end points that are one point (within
    ``tol``) are moved onto it exactly, so that loops close exactly."""
    if not len(seg):
        return seg, seg, 0
    pts = seg.reshape(-1, 2)
    tree = cKDTree(pts)
    pairs = tree.query_pairs(tol, output_type="ndarray")
    n = len(pts)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, node = connected_components(g, directed=False)
    node = node.reshape(-1, 2)
    keep = node[:, 0] != node[:, 1]
    seg, node = seg[keep], node[keep]
    if not len(seg):
        return seg, seg, 0
    n_orig = len(seg)
    n_nodes = int(node.max()) + 1
    degree = np.bincount(node.ravel(), minlength=n_nodes)
    first = np.full(n_nodes, -1)
    first[node[:, 1]] = np.arange(len(node)) * 2 + 1
    first[node[:, 0]] = np.arange(len(node)) * 2
    where = seg.reshape(-1, 2)[first]  # a position of each node (-1 for none: unused)
    loose = np.flatnonzero(degree % 2 == 1)
    extra_seg, extra_node = [], []
    if len(loose) > 1 and max_gap > 0:
        d = np.linalg.norm(where[loose][:, None] - where[loose][None], axis=-1)
        iu = np.triu_indices(len(loose), 1)
        used = np.zeros(len(loose), dtype=bool)
        for k in np.argsort(d[iu], kind="stable"):
            i, j = iu[0][k], iu[1][k]
            if d[i, j] > max_gap:
                break
            if used[i] or used[j]:
                continue
            used[i] = used[j] = True
            extra_seg.append([where[loose[i]], where[loose[j]]])
            extra_node.append([loose[i], loose[j]])
    if extra_seg:
        seg = np.concatenate([seg, np.array(extra_seg)])
        node = np.concatenate([node, np.array(extra_node)])
        degree = np.bincount(node.ravel(), minlength=n_nodes)
    g = coo_matrix((np.ones(len(node)), (node[:, 0], node[:, 1])), shape=(n_nodes, n_nodes))
    _, comp = connected_components(g, directed=False)
    odd = np.bincount(comp, weights=degree % 2, minlength=comp.max() + 1)
    closed = odd[comp[node[:, 0]]] == 0
    if snap:
        seg = where[node]
    return seg[closed], seg[:n_orig][~closed[:n_orig]], int(odd.sum())


def _even_odd(out: np.ndarray, seg: np.ndarray, res: float) -> None:
    """Mark the cells of ``out`` whose centre lies inside the closed loops of ``seg`` (map
    frame, metres) by the even-odd rule."""
    if not len(seg):
        return
    H, W = out.shape
    y0, y1 = seg[:, 0, 1], seg[:, 1, 1]
    ymin, ymax = np.minimum(y0, y1), np.maximum(y0, y1)
    # rows whose centre y satisfies ymin <= yc < ymax
    ra = np.clip(np.ceil(ymin / res - 0.5).astype(np.int64), 0, H)
    rb = np.clip(np.ceil(ymax / res - 0.5).astype(np.int64), 0, H)
    cnt = np.maximum(rb - ra, 0)
    if cnt.sum() == 0:
        return
    idx = np.repeat(np.arange(len(seg)), cnt)
    r = ra[idx] + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    yc = (r + 0.5) * res
    sx0, sy0 = seg[idx, 0, 0], seg[idx, 0, 1]
    sx1, sy1 = seg[idx, 1, 0], seg[idx, 1, 1]
    x = sx0 + (yc - sy0) * (sx1 - sx0) / (sy1 - sy0)
    col = np.clip(np.floor(x / res - 0.5).astype(np.int64) + 1, 0, W)
    toggles = np.zeros((H, W + 1), dtype=np.int32)
    np.add.at(toggles, (r, col), 1)
    out |= (np.cumsum(toggles, axis=1)[:, :W] & 1).astype(bool)


def section_cells(
    collisions: Sequence[Collision],
    info: GridInfo,
    height: float = LASER_HEIGHT,
    *,
    max_gap: float = MAX_GAP,
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(outline, solid, open): cells meeting a surface at ``height``; cells meeting a solid's
    cross-section there (outline plus closed interiors); names of collisions whose
    cross-section did not close (their interior is not filled)."""
    outline = np.zeros(info.shape, dtype=bool)
    solid = np.zeros(info.shape, dtype=bool)
    open_names = []
    tris = [c.triangles for c in collisions]
    if tris:
        allt = _map_xy(np.concatenate(tris), info)
        zs = allt[..., 2]
        near = (zs.max(axis=1) >= height) & (zs.min(axis=1) <= height)
        _fill_polygons(outline, *_slab_polygons(allt[near], height, height), info.resolution)
    for c in collisions:
        zs = c.triangles[..., 2]
        if not len(zs) or zs.min() > height or zs.max() < height:
            continue
        seg = section_segments(_map_xy(c.triangles, info), height)
        if not len(seg):
            continue
        loops, loose = closed_loops(seg, max_gap=max_gap)
        if loose:
            open_names.append(c.name)
        _even_odd(solid, loops, info.resolution)
    return outline, solid | outline, tuple(open_names)


def collision_cells(
    world: GazeboWorld | Sequence[Collision],
    info: GridInfo,
    *,
    body: tuple[float, float] = BODY_BAND,
    laser_height: float = LASER_HEIGHT,
    ground_clearance: float = GROUND_CLEARANCE,
    max_gap: float = MAX_GAP,
) -> CollisionCells:
    """Collidable, laser-visible and hidden cells of a world on grid ``info``.

    ``collidable``: cells whose area meets collision geometry with
    ``body[0] + ground_clearance <= z <= body[1]``, plus the interiors of solids cut at the
    laser height (which must lie in the band). ``laser_visible``: cells meeting the solids'
    cross-section at ``laser_height``. ``max_gap``: see :func:`closed_loops`.
    """
    collisions = world.collisions if isinstance(world, GazeboWorld) else list(world)
    z_lo, z_hi = body[0] + ground_clearance, body[1]
    if not z_lo <= laser_height <= z_hi:
        raise ValueError(f"laser height {laser_height} is outside the body band [{z_lo}, {z_hi}]")
    tri = np.concatenate([c.triangles for c in collisions]) if collisions else np.zeros((0, 3, 3))
    surface = rasterize_slab(tri, info, z_lo, z_hi)
    outline, solid, open_names = section_cells(collisions, info, laser_height, max_gap=max_gap)
    return CollisionCells(
        collidable=surface | solid,
        laser_visible=solid,
        laser_outline=outline,
        open_sections=open_names,
    )


def truth_labels(
    collidable: np.ndarray,
    info: GridInfo,
    free_point: tuple[float, float],
    radius: float = 0.275,
    *,
    clearance: float = 0.0,
) -> np.ndarray:
    """(rows, cols) int8 ground truth COLLISION 1 / FREE 0 / IGNORE -1 by the project's
    wavefront rule (:func:`sims.ground_truth.wavefront_labels`), seeded from the free space the
    robot centre can reach from ``free_point`` (world frame of ``info``). Raises
    ScenarioError when the point is off the grid or not free."""
    seeds = reachable_from(info, collidable, free_point, radius, clearance=clearance)
    if not seeds.any():
        raise ScenarioError(
            f"free point ({free_point[0]:g}, {free_point[1]:g}) is off the grid or within "
            f"{radius:g} m of an obstacle: the robot cannot stand there"
        )
    return wavefront_labels(collidable, seeds)


def dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    """``mask`` grown by ``cells`` cells (8-connected), for tolerant overlap counts."""
    if cells <= 0:
        return mask.copy()
    return ndi.binary_dilation(mask, structure=np.ones((3, 3), bool), iterations=cells)


# --------------------------------------------------------------------------- frame alignment


def padded_grid(info: GridInfo, pad: int) -> GridInfo:
    """``info`` grown by ``pad`` cells on every side (same frame and resolution)."""
    c, s = math.cos(info.origin_yaw), math.sin(info.origin_yaw)
    d = pad * info.resolution
    return GridInfo(
        info.resolution,
        info.width + 2 * pad,
        info.height + 2 * pad,
        info.origin_x - c * d + s * d,
        info.origin_y - s * d - c * d,
        info.origin_yaw,
    )


def shifted_grid(info: GridInfo, dr: int, dc: int) -> GridInfo:
    """The grid on which world geometry moved by (``dr`` rows, ``dc`` cols) lands on the cells
    of ``info``: rasterising a world on it gives arrays indexed like the map's cells when the
    map shows world point p at p + (dc, dr) cells."""
    c, s = math.cos(info.origin_yaw), math.sin(info.origin_yaw)
    dx, dy = dc * info.resolution, dr * info.resolution
    return GridInfo(
        info.resolution,
        info.width,
        info.height,
        info.origin_x - (c * dx - s * dy),
        info.origin_y - (s * dx + c * dy),
        info.origin_yaw,
    )


def translation_f1(
    occupied: np.ndarray,
    world_padded: np.ndarray,
    pad: int,
    region: np.ndarray | None = None,
) -> np.ndarray:
    """(2 pad + 1, 2 pad + 1) F1 overlap of the map's ``occupied`` cells (rows, cols) with
    world cells moved by every integer shift: entry ``[pad + dr, pad + dc]`` compares map cell
    (r, c) with world cell (r - dr, c - dc) of ``world_padded``, the world rasterised on
    :func:`padded_grid` ``(info, pad)``. F1 = 2 |both| / (|occupied| + |world cells on the
    map|), both counted only within ``region`` (map cells; default all)."""
    from scipy.signal import correlate

    region = np.ones(occupied.shape, dtype=bool) if region is None else region
    m = (occupied & region).astype(np.float64)
    w = world_padded.astype(np.float64)
    both = np.rint(correlate(w, m, mode="valid", method="fft"))
    count = np.rint(correlate(w, region.astype(np.float64), mode="valid", method="fft"))
    denom = m.sum() + count
    f1 = np.divide(2.0 * both, denom, out=np.zeros_like(both), where=denom > 0)
    return f1[::-1, ::-1]  # correlate index i = pad - dr


def rotated(collisions: Sequence[Collision], angle: float, about=(0.0, 0.0)) -> list[Collision]:
    """The collisions turned by ``angle`` radians about the vertical axis through ``about``."""
    m = np.eye(4)
    m[:3, :3] = _axis_angle((0, 0, 1), angle)[:3, :3]
    ax, ay = about
    m[:2, 3] = np.array([ax, ay]) - m[:2, :2] @ np.array([ax, ay])
    return [
        Collision(c.name, c.geometry, _apply(m, c.triangles), c.static, c.source)
        for c in collisions
    ]


# --------------------------------------------------------------------------- a navstack world

#: Half-width of the strip that stands for an open cross-section (a sheet with no inside).
SHEET_HALF_WIDTH = 5e-4
#: Hidden parts stop this far short of the laser height (above or below it).
_HIDDEN_Z_GAP = 1e-3


def _cluster(values: np.ndarray, tol: float) -> np.ndarray:
    """Sorted distinct values, those within ``tol`` of the previous one merged into it."""
    v = np.sort(np.asarray(values, dtype=np.float64))
    if not len(v):
        return v
    return v[np.r_[True, np.diff(v) > tol]]


def convex_pieces(seg: np.ndarray, *, tol: float = 1e-9) -> list[np.ndarray]:
    """Convex polygons ((K, 2) vertices, counter-clockwise) whose union is the even-odd inside
    of the closed loops ``seg`` (M, 2, 2), as :func:`_even_odd` fills them.

    A sweep decomposition: the plane is cut into horizontal slabs at every end point's y and
    wherever two segments cross; the segments crossing a slab, sorted by x, bound the inside in
    pairs (even-odd), each pair a trapezoid. A trapezoid standing on the top edge of one below
    it joins it while the union stays convex (its left side turning right going up, its right
    side turning left), so a convex loop comes out as one piece and a wall as few. Pieces may
    touch but never overlap; collinear and repeated vertices are dropped.
    """
    s = np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2)
    if not len(s):
        return []
    s = np.where((s[:, 0, 1] > s[:, 1, 1])[:, None, None], s[:, ::-1], s)  # bottom -> top
    x0, y0, x1, y1 = s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1]
    breaks = _cluster(np.concatenate([y0, y1]), tol)

    def snap(y: np.ndarray) -> np.ndarray:
        return np.searchsorted(breaks, y + tol, side="right") - 1

    for _ in range(100):  # add the y of crossings inside slabs until there are none
        i0, i1 = snap(y0), snap(y1)
        ok = np.flatnonzero(i1 > i0)  # horizontal segments bound no slab
        cnt = i1[ok] - i0[ok]
        sid = np.repeat(ok, cnt)
        k = i0[sid] + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        slope = (x1[sid] - x0[sid]) / (y1[sid] - y0[sid])
        # x where each segment crosses its slab's bottom (break k) and top (k + 1); its own
        # end points exactly, so that a loop's segments meet there
        xb = np.where(k == i0[sid], x0[sid], x0[sid] + (breaks[k] - y0[sid]) * slope)
        xt = np.where(k + 1 == i1[sid], x1[sid], x0[sid] + (breaks[k + 1] - y0[sid]) * slope)
        order = np.lexsort((xb + xt, k))
        sid, k, xb, xt, slope = sid[order], k[order], xb[order], xt[order], slope[order]
        same = k[1:] == k[:-1]
        bad = np.flatnonzero(same & ((xb[:-1] > xb[1:] + tol) | (xt[:-1] > xt[1:] + tol)))
        if not len(bad):
            break
        a, b = bad, bad + 1
        with np.errstate(divide="ignore", invalid="ignore"):
            # x = xb + (y - yb) * slope on both lines
            yb = breaks[k[a]]
            yc = yb + (xb[b] - xb[a]) / (slope[a] - slope[b])
        inside = np.isfinite(yc) & (yc > yb + tol) & (yc < breaks[k[a] + 1] - tol)
        if not inside.any():
            break
        breaks = _cluster(np.concatenate([breaks, yc[inside]]), tol)

    if not len(k):
        return []
    # even-odd pairs within each slab: positions 0-1, 2-3, ... of its sorted segments
    start = np.r_[True, k[1:] != k[:-1]]
    first = np.maximum.accumulate(np.where(start, np.arange(len(k)), 0))
    pos = np.arange(len(k)) - first
    left = np.flatnonzero((pos % 2 == 0) & np.r_[k[1:] == k[:-1], False])
    right = left + 1
    wide = (xb[right] - xb[left] > tol) | (xt[right] - xt[left] > tol)
    left, right = left[wide], right[wide]

    pieces: list[list[list[tuple[float, float]]]] = []
    below: dict = {}  # pieces whose top edge is this slab's bottom, by that edge's x pair
    ending: dict = {}  # pieces whose top edge is this slab's top
    slab = -2
    for li, ri in zip(left.tolist(), right.tolist(), strict=True):
        kk = int(k[li])
        if kk != slab:  # a new slab: the pieces ending at its bottom may grow into it
            below, ending = (ending if kk == slab + 1 else {}), {}
            slab = kk
        ya, yb_ = float(breaks[kk]), float(breaks[kk + 1])
        bl, br = (float(xb[li]), ya), (float(xb[ri]), ya)
        tl, tr = (float(xt[li]), yb_), (float(xt[ri]), yb_)
        piece = below.pop((round(bl[0], 7), round(br[0], 7)), None)
        if piece is not None:
            (l0, l1), (r0, r1) = piece[0][-2:], piece[1][-2:]
            turn_l = (l1[0] - l0[0]) * (tl[1] - l1[1]) - (l1[1] - l0[1]) * (tl[0] - l1[0])
            turn_r = (r1[0] - r0[0]) * (tr[1] - r1[1]) - (r1[1] - r0[1]) * (tr[0] - r1[0])
            if turn_l <= 1e-12 and turn_r >= -1e-12:
                piece[0].append(tl)
                piece[1].append(tr)
            else:
                piece = None
        if piece is None:
            piece = [[bl, tl], [br, tr]]
            pieces.append(piece)
        ending[(round(tl[0], 7), round(tr[0], 7))] = piece
    out = []
    for lefts, rights in pieces:
        poly = _clean_polygon(np.array(rights + lefts[::-1]), tol)
        if poly is not None:
            out.append(poly)
    return out


def _clean_polygon(pts: np.ndarray, tol: float) -> np.ndarray | None:
    """``pts`` without repeated and collinear vertices; None when less than a sliver is left."""
    for _ in range(3):
        if len(pts) < 3:
            return None
        pts = pts[np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1) > tol]
        if len(pts) < 3:
            return None
        d0 = pts - np.roll(pts, 1, axis=0)
        d1 = np.roll(pts, -1, axis=0) - pts
        keep = np.abs(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]) > 1e-12
        if keep.all():
            break
        pts = pts[keep]
    if len(pts) < 3:
        return None
    x, y = pts[:, 0], pts[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return pts if area > 1e-10 else None


def _inside(points: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(P,) bool: points inside the loops ``seg`` (M, 2, 2) by the even-odd rule."""
    out = np.zeros(len(points), dtype=bool)
    y0, y1 = seg[:, 0, 1], seg[:, 1, 1]
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = (seg[:, 1, 0] - seg[:, 0, 0]) / (y1 - y0)
    step = max(1, (1 << 20) // max(len(seg), 1))
    for i in range(0, len(points), step):
        px, py = points[i : i + step, :1], points[i : i + step, 1:]
        crosses = (lo <= py) & (py < hi)
        x = seg[:, 0, 0] + (py - y0) * inv
        out[i : i + step] = (np.sum(crosses & (x > px), axis=1) % 2).astype(bool)
    return out


def lone_segments(seg: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """The segments of closed loops ``seg`` (M, 2, 2) with the outside on both sides: a
    surface the even-odd rule cancels (a face the mesh holds twice) that a laser still hits."""
    seg = np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2)
    if not len(seg):
        return seg
    mid = seg.mean(axis=1)
    d = seg[:, 1] - seg[:, 0]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(
        np.linalg.norm(d, axis=1, keepdims=True), 1e-300
    )
    inside = _inside(np.concatenate([mid + eps * n, mid - eps * n]), seg)
    return seg[~inside[: len(seg)] & ~inside[len(seg) :]]


def sheet_strips(seg: np.ndarray, half_width: float = SHEET_HALF_WIDTH) -> list[np.ndarray]:
    """Counter-clockwise rectangles ``half_width`` either side of each segment (M, 2, 2): an
    open cross-section (a sheet with no inside) as convex parts a laser can hit."""
    out = []
    for p, q in np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2):
        d = q - p
        n = float(np.hypot(*d))
        if n <= 1e-9:
            continue
        off = np.array([-d[1], d[0]]) * (half_width / n)
        out.append(np.array([p - off, q - off, q + off, p + off]))
    return out


def mask_rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """(row0, row1, col0, col1), ends exclusive: rectangles that tile the True cells of
    ``mask`` exactly (each row's runs, stacked while the run below has the same columns)."""
    rects = []
    active: dict[tuple[int, int], int] = {}
    H = mask.shape[0]
    for r in range(H + 1):
        runs: set[tuple[int, int]] = set()
        if r < H:
            d = np.diff(np.r_[0, mask[r].astype(np.int8), 0])
            runs = set(
                zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True)
            )
        for key in [key for key in active if key not in runs]:
            rects.append((active.pop(key), r, *key))
        for key in runs:
            active.setdefault(key, r)
    return sorted(rects)


def rebuild_grid(
    world: GazeboWorld | Sequence[Collision],
    resolution: float = 0.05,
    *,
    margin: float = 0.5,
    body: tuple[float, float] = BODY_BAND,
    ground_clearance: float = GROUND_CLEARANCE,
    align: tuple[float, float] = (0.0, 0.0),
) -> GridInfo:
    """The grid a world is rebuilt on: the x, y extent of the geometry within the body band
    plus ``margin`` metres, its cell corners on the lattice through ``align`` (a map's origin,
    so that the grid's cells are that map's)."""
    collisions = world.collisions if isinstance(world, GazeboWorld) else list(world)
    z_lo, z_hi = body[0] + ground_clearance, body[1]
    tri = np.concatenate([c.triangles for c in collisions]) if collisions else np.zeros((0, 3, 3))
    zs = tri[..., 2]
    tri = tri[(zs.max(axis=1) >= z_lo) & (zs.min(axis=1) <= z_hi)]
    if not len(tri):
        raise ScenarioError("the world has no collision geometry within the robot's body band")
    xy = tri[..., :2].reshape(-1, 2)
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    ax, ay = align
    ox = ax + math.floor((lo[0] - ax) / resolution + 1e-9) * resolution
    oy = ay + math.floor((lo[1] - ay) / resolution + 1e-9) * resolution
    w = math.ceil((hi[0] - ox) / resolution - 1e-9)
    h = math.ceil((hi[1] - oy) / resolution - 1e-9)
    return GridInfo(resolution, int(w), int(h), float(ox), float(oy), 0.0)


@dataclass(frozen=True)
class RebuiltWorld:
    """A Gazebo world rebuilt as a navstack :class:`~sims.world.World` on a grid.

    The world's frame is the Gazebo frame moved by ``-offset``, so that
    ``sims.ground_truth.world_grid(world, resolution, margin)`` is ``info`` moved the same way:
    cell (r, c) of a map made in the rebuilt world is cell (r, c) of ``info``.
    """

    world: World
    info: GridInfo  #: the Gazebo-frame grid it was rebuilt on
    offset: tuple[float, float]  #: Gazebo (x, y) = rebuilt world (x, y) + offset
    margin: float  #: metres of ``info`` either side of the world's area
    cells: CollisionCells  #: :func:`collision_cells` of the Gazebo world on ``info``
    counts: dict  #: part and vertex counts

    def grid(self) -> GridInfo:
        """``info`` in the rebuilt world's frame: ``world_grid(world, resolution, margin)``."""
        return GridInfo(
            self.info.resolution, self.info.width, self.info.height, -self.margin, -self.margin
        )

    def to_gazebo(self, grid):
        """An ``OccupancyGrid`` on the rebuilt world's grid, placed on ``info`` (same cells)."""
        import dataclasses

        if grid.info.shape != self.info.shape:
            raise ValueError(f"grid shape {grid.info.shape} != rebuilt grid {self.info.shape}")
        return dataclasses.replace(grid, info=self.info, meta=dict(grid.meta))


def rebuild_world(
    world: GazeboWorld,
    info: GridInfo,
    free_point: tuple[float, float],
    *,
    name: str = "gazebo",
    margin: float = 0.5,
    body: tuple[float, float] = BODY_BAND,
    laser_height: float = LASER_HEIGHT,
    ground_clearance: float = GROUND_CLEARANCE,
    max_gap: float = MAX_GAP,
) -> RebuiltWorld:
    """A navstack world with the Gazebo world's collision geometry, on grid ``info``
    (Gazebo frame, ``origin_yaw`` 0; :func:`rebuild_grid` makes one).

    What the laser sees: each collision's cross-section at ``laser_height`` (its closed loops,
    as :func:`section_cells` fills them) cut into convex pieces (:func:`convex_pieces`), and
    each open piece of it (a sheet) as a thin strip (:func:`sheet_strips`); these parts span
    the body band, so the robot hits them too. What only the robot hits: every collidable cell
    of :func:`collision_cells` that those parts do not cover, tiled into cell-exact rectangles
    (:func:`mask_rectangles`) whose height range stays clear of the laser: above it where
    geometry above the laser height meets the cell, else below it. So
    ``sims.ground_truth.obstacle_cells`` of the rebuilt world is the collidable mask of
    :func:`collision_cells` plus, at most, cells that a piece's border grazes where no surface
    is (a joined gap, a sheet's strip); :func:`rebuild_agreement` counts them. Parts are
    grouped into one item per top-level model (type ``gazebo:<model>``); the hidden
    rectangles are the item ``gazebo:hidden``. ``free_point`` (Gazebo frame) becomes the
    world's free point.
    """
    if info.origin_yaw != 0.0:
        raise ValueError("rebuild_world needs a grid with origin_yaw 0")
    res = info.resolution
    width, height = info.width * res - 2 * margin, info.height * res - 2 * margin
    if width <= 0 or height <= 0:
        raise ValueError(f"grid {info.width} x {info.height} cells is smaller than its margins")
    offset = (info.origin_x + margin, info.origin_y + margin)
    z_lo, z_hi = body[0] + ground_clearance, body[1]
    cells = collision_cells(
        world,
        info,
        body=body,
        laser_height=laser_height,
        ground_clearance=ground_clearance,
        max_gap=max_gap,
    )

    by_model: dict[str, list[Part]] = {}
    n_pieces = n_strips = n_vertices = 0
    for c in world.collisions:
        zs = c.triangles[..., 2]
        if not len(zs) or zs.min() > laser_height or zs.max() < laser_height:
            continue
        seg = section_segments(_map_xy(c.triangles, info), laser_height)
        if not len(seg):
            continue
        closed, sheet, _ = split_loops(seg, max_gap=max_gap, snap=True)
        pieces = convex_pieces(closed)
        strips = sheet_strips(np.concatenate([sheet, lone_segments(closed)]))
        n_pieces, n_strips = n_pieces + len(pieces), n_strips + len(strips)
        parts = by_model.setdefault(c.name.split("::")[0], [])
        for k, poly in enumerate(pieces + strips):
            pts = poly - margin  # map frame -> rebuilt world frame
            n_vertices += len(pts)
            parts.append(
                Part(
                    f"{c.name}#{k}",
                    "polygon",
                    tuple((float(x), float(y)) for x, y in pts),
                    z_lo,
                    z_hi,
                )
            )
    items = [Item(f"gazebo:{m}", (0.0, 0.0, 0.0), parts) for m, parts in by_model.items()]

    rebuilt_info = GridInfo(res, info.width, info.height, -margin, -margin, 0.0)
    visible = rasterize([p for item in items for p in item.parts], rebuilt_info)
    hidden = cells.collidable & ~visible
    tri = np.concatenate([c.triangles for c in world.collisions]) if world.collisions else None
    above = (
        rasterize_slab(tri, info, laser_height + _HIDDEN_Z_GAP, z_hi)
        if tri is not None
        else np.zeros(info.shape, bool)
    )
    hidden_parts = []
    for label, mask, zr in (
        ("above", hidden & above, (laser_height + _HIDDEN_Z_GAP, z_hi)),
        ("below", hidden & ~above, (z_lo, laser_height - _HIDDEN_Z_GAP)),
    ):
        for k, (r0, r1, c0, c1) in enumerate(mask_rectangles(mask)):
            x0, x1 = c0 * res - margin, c1 * res - margin
            y0, y1 = r0 * res - margin, r1 * res - margin
            pts = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
            hidden_parts.append(Part(f"hidden_{label}#{k}", "polygon", pts, *zr))
    if hidden_parts:
        items.append(Item("gazebo:hidden", (0.0, 0.0, 0.0), hidden_parts))

    fx, fy = free_point
    rebuilt = World(
        name=name,
        category="gazebo",
        seed=0,
        width=width,
        height=height,
        walls=[],
        items=items,
        free_point=(fx - offset[0], fy - offset[1]),
    )
    counts = {
        "visible_pieces": n_pieces,
        "sheet_strips": n_strips,
        "visible_vertices": n_vertices,
        "hidden_rectangles": len(hidden_parts),
        "parts": n_pieces + n_strips + len(hidden_parts),
        "items": len(items),
        "laser_visible_cells_not_covered": int((cells.laser_visible & ~visible).sum()),
    }
    return RebuiltWorld(
        world=rebuilt, info=info, offset=offset, margin=margin, cells=cells, counts=counts
    )


def rebuild_agreement(rebuilt: RebuiltWorld, robot=None) -> dict:
    """How the rebuilt world's ground truth (``sims.ground_truth``, its laser's parts) agrees
    with :func:`collision_cells` on the same cells: counts of cells only one side marks, and
    of those more than one cell (8-connected) from the other side's cells."""
    from sims.ground_truth import collision_labels, obstacle_cells, world_grid
    from sims.robot import RobotSpec

    robot = robot or RobotSpec()
    world, cells = rebuilt.world, rebuilt.cells
    info = world_grid(world, rebuilt.info.resolution, rebuilt.margin)
    if info.shape != rebuilt.info.shape:
        raise ValueError(f"rebuilt world grid {info.shape} != {rebuilt.info.shape}")

    def compare(mine: np.ndarray, theirs: np.ndarray) -> dict:
        only_mine, only_theirs = mine & ~theirs, theirs & ~mine
        return {
            "equal": bool(not only_mine.any() and not only_theirs.any()),
            "cells": int(theirs.sum()),
            "only_rebuilt": int(only_mine.sum()),
            "only_gazebo": int(only_theirs.sum()),
            "beyond_one_cell": int(
                (only_mine & ~dilate(theirs, 1)).sum() + (only_theirs & ~dilate(mine, 1)).sum()
            ),
        }

    collidable = obstacle_cells(world, info, robot)
    seen = rasterize([p for p in world.parts() if p.laser_visible(robot.laser.height)], info)
    labels = collision_labels(world, info, robot)
    truth = truth_labels(
        cells.collidable,
        rebuilt.info,
        (world.free_point[0] + rebuilt.offset[0], world.free_point[1] + rebuilt.offset[1]),
        robot.radius,
    )
    return {
        "collidable": compare(collidable, cells.collidable),
        "laser_visible": compare(seen, cells.laser_visible),
        "labels_equal": bool(np.array_equal(labels, truth)),
        "labels_differing_cells": int((labels != truth).sum()),
    }
