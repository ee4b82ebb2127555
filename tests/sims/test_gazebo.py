"""Gazebo SDF worlds as ground truth: parsing, meshes, transforms, rasterisation, errors.

Every fixture is a tiny hand-written SDF, COLLADA or STL file made here in tmp_path; nothing
comes from a real world's files.
"""

from __future__ import annotations

import importlib.util
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from navstack.errors import NavstackError, ScenarioError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.mapio import load_map, save_map
from sims import gazebo
from sims.geometry import Part, rasterize
from sims.geometry import box as part_box
from sims.ground_truth import COLLISION, FREE, IGNORE, collision_labels, grid_to_labels, world_grid
from sims.world import Item, World

ROOT = Path(__file__).resolve().parents[2]
RES = 0.05
GRID = GridInfo(RES, 100, 80, 0.0, 0.0)  # 5 x 4 m


# --------------------------------------------------------------------------- fixtures


def _sdf_world(body: str) -> str:
    return f'<?xml version="1.0"?>\n<sdf version="1.6"><world name="w">{body}</world></sdf>\n'


def _pose(p) -> str:
    return f"<pose>{' '.join(str(v) for v in p)}</pose>"


def _box_model(name, pose, size, static=True) -> str:
    return (
        f'<model name="{name}"><static>{str(static).lower()}</static>{_pose(pose)}'
        f'<link name="link"><collision name="c"><geometry><box><size>{" ".join(map(str, size))}'
        "</size></box></geometry></collision></link></model>"
    )


def _table(pose=(2.0, 2.0, 0.0, 0, 0, 0)) -> str:
    """A 1.0 x 0.6 m table: a 5 cm top at 0.70-0.75 m on four 2 cm-radius cylinder legs."""
    legs = "".join(
        f'<collision name="leg_{i}">{_pose((sx * 0.45, sy * 0.25, 0.35, 0, 0, 0))}<geometry>'
        "<cylinder><radius>0.02</radius><length>0.7</length></cylinder></geometry></collision>"
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)))
    )
    return (
        f'<model name="table"><static>true</static>{_pose(pose)}<link name="link">'
        f'<collision name="top">{_pose((0, 0, 0.725, 0, 0, 0))}<geometry><box><size>1.0 0.6 0.05'
        f"</size></box></geometry></collision>{legs}</link></model>"
    )


def _walls(w=5.0, h=4.0, t=0.1, z=2.5) -> str:
    """Four walls standing inside [0, w] x [0, h], as box models."""
    return "".join(
        _box_model(n, (cx, cy, z / 2, 0, 0, 0), (sx, sy, z))
        for n, cx, cy, sx, sy in (
            ("wall_s", w / 2, t / 2, w, t),
            ("wall_n", w / 2, h - t / 2, w, t),
            ("wall_w", t / 2, h / 2, t, h - 2 * t),
            ("wall_e", w - t / 2, h / 2, t, h - 2 * t),
        )
    )


def _box_vertices(x0, x1, y0, y1, z0, z1) -> np.ndarray:
    return np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float)


# the six quads of _box_vertices' box, outward
_QUADS = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]


def _dae(
    vertices: np.ndarray,
    *,
    node: str = "",
    unit: float | None = 1.0,
    up: str = "Z_UP",
    primitive: str = "polylist",
) -> str:
    """A COLLADA document with one mesh (quads as a polylist, or triangles) in one node."""
    pos = " ".join(f"{v:.6f}" for v in np.asarray(vertices).ravel())
    n = len(vertices)
    if primitive == "polylist":
        prim = (
            f'<polylist count="6"><input semantic="VERTEX" source="#g-v" offset="0"/>'
            f'<input semantic="NORMAL" source="#g-pos" offset="1"/><vcount>{"4 " * 6}'
            f"</vcount><p>{' '.join(f'{i} {i}' for q in _QUADS for i in q)}</p></polylist>"
        )
    else:
        tris = [(q[0], q[k], q[k + 1]) for q in _QUADS for k in (1, 2)]
        prim = (
            f'<triangles count="12"><input semantic="VERTEX" source="#g-v" offset="0"/>'
            f"<p>{' '.join(str(i) for t in tris for i in t)}</p></triangles>"
        )
    unit_xml = f'<unit meter="{unit}" name="u"/>' if unit is not None else ""
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">'
        f"<asset>{unit_xml}<up_axis>{up}</up_axis></asset>"
        '<library_geometries><geometry id="g" name="g"><mesh>'
        f'<source id="g-pos"><float_array id="g-pos-array" count="{3 * n}">{pos}</float_array>'
        f'<technique_common><accessor source="#g-pos-array" count="{n}" stride="3">'
        '<param name="X" type="float"/><param name="Y" type="float"/>'
        '<param name="Z" type="float"/></accessor></technique_common></source>'
        '<vertices id="g-v"><input semantic="POSITION" source="#g-pos"/></vertices>'
        f"{prim}</mesh></geometry></library_geometries>"
        # the scene and its node share an id, as FBX exporters write them
        '<library_visual_scenes><visual_scene id="s" name="s">'
        f'<node id="s" name="n">{node}<instance_geometry url="#g"/></node>'
        '</visual_scene></library_visual_scenes><scene><instance_visual_scene url="#s"/></scene>'
        "</COLLADA>\n"
    )


def _model_dir(root: Path, name: str, sdf_body: str, files: dict[str, str | bytes]) -> Path:
    d = root / name
    (d / "meshes").mkdir(parents=True)
    (d / "model.config").write_text(
        f'<?xml version="1.0"?><model><name>{name}</name><sdf version="1.6">model.sdf</sdf></model>'
    )
    (d / "model.sdf").write_text(
        f'<?xml version="1.0"?><sdf version="1.6"><model name="{name}">{sdf_body}</model></sdf>'
    )
    for rel, content in files.items():
        p = d / rel
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    return d


def _mesh_link(uri: str, link_pose=(0, 0, 0, 0, 0, 0), col_pose=(0, 0, 0, 0, 0, 0), scale=None):
    sc = f"<scale>{' '.join(map(str, scale))}</scale>" if scale else ""
    return (
        f'<link name="link">{_pose(link_pose)}<collision name="collision">{_pose(col_pose)}'
        f"<geometry><mesh><uri>{uri}</uri>{sc}</mesh></geometry></collision></link>"
    )


def _world_file(tmp_path: Path, body: str, name: str = "test.world") -> Path:
    (tmp_path / "worlds").mkdir(exist_ok=True)
    p = tmp_path / "worlds" / name
    p.write_text(_sdf_world(body))
    return p


def _cells_box(mask: np.ndarray, info: GridInfo = GRID) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) world extent of the marked cells."""
    rows, cols = np.nonzero(mask)
    ox, oy, r = info.origin_x, info.origin_y, info.resolution
    x0, x1 = ox + cols.min() * r, ox + (cols.max() + 1) * r
    return (x0, x1, oy + rows.min() * r, oy + (rows.max() + 1) * r)


def _at(mask: np.ndarray, x: float, y: float, info: GridInfo = GRID):
    r, c = info.world_to_cell(np.array([[x, y]]))[0]
    return mask[r, c]


# --------------------------------------------------------------------------- primitives


def test_a_table_top_is_collidable_but_hidden_and_its_legs_are_seen(tmp_path: Path) -> None:
    world = gazebo.load_world(_world_file(tmp_path, _table()))
    assert len(world.collisions) == 5 and all(c.static for c in world.collisions)
    assert {c.geometry for c in world.collisions} == {"box", "cylinder"}
    cells = gazebo.collision_cells(world, GRID)
    # the top covers [1.5, 2.5] x [1.7, 2.3] exactly: 20 x 12 cells, legs inside it
    assert cells.collidable.sum() == 240
    assert _cells_box(cells.collidable) == pytest.approx((1.5, 2.5, 1.7, 2.3), abs=1e-9)
    assert not _at(cells.laser_visible, 2.0, 2.0) and _at(cells.hidden, 2.0, 2.0)
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        x, y = 2.0 + sx * 0.45, 2.0 + sy * 0.25
        assert _at(cells.collidable, x, y) and _at(cells.laser_visible, x, y), (x, y)
        assert not _at(cells.hidden, x, y)
    # only the legs are seen: 2 cm discs centred on cell corners claim 4 cells each
    assert cells.laser_visible.sum() == 16
    assert cells.hidden.sum() == 240 - 16
    assert np.array_equal(cells.hidden, cells.collidable & ~cells.laser_visible)


def test_a_thin_cylinder_is_never_lost_and_is_meshed_conservatively(tmp_path: Path) -> None:
    cx, cy, r = 2.0121, 1.5377, 0.01
    body = (
        f'<model name="post">{_pose((cx, cy, 0.3, 0, 0, 0))}<link name="l"><collision name="c">'
        f"<geometry><cylinder><radius>{r}</radius><length>0.6</length></cylinder></geometry>"
        "</collision></link></model>"
    )
    cells = gazebo.collision_cells(gazebo.load_world(_world_file(tmp_path, body)), GRID)
    xs, ys = GRID.cell_centres()
    h = RES / 2
    d = np.hypot(np.clip(cx, xs - h, xs + h) - cx, np.clip(cy, ys - h, ys + h) - cy)
    assert np.all(cells.collidable[d < r - 1e-5])  # every cell the true disc meets
    assert not np.any(cells.collidable[d > r * 1.01])  # and nothing 1 % beyond it
    assert np.array_equal(cells.collidable, cells.laser_visible)


def test_geometry_above_the_body_or_on_the_floor_is_not_an_obstacle(tmp_path: Path) -> None:
    body = (
        _box_model("lamp", (1.0, 1.0, 1.5, 0, 0, 0), (0.4, 0.4, 0.4))  # 1.3 - 1.7 m
        + _box_model("floor", (2.5, 2.0, -0.05, 0, 0, 0), (5.0, 4.0, 0.1))  # top at z = 0
        + _box_model("rug", (3.5, 2.0, 0.005, 0, 0, 0), (1.0, 1.0, 0.01))  # 1 cm rug
        + '<model name="ground_plane"><static>true</static><link name="link">'
        '<collision name="collision"><geometry><plane><normal>0 0 1</normal><size>100 100</size>'
        "</plane></geometry></collision></link></model>"
    )
    world = gazebo.load_world(_world_file(tmp_path, body))
    assert world.skipped == ["ground_plane::link::collision: ground plane"]
    cells = gazebo.collision_cells(world, GRID)
    assert not cells.collidable.any() and not cells.laser_visible.any()


def test_a_rotated_box_covers_every_cell_it_meets(tmp_path: Path) -> None:
    yaw = math.radians(30)
    body = _box_model("crate", (2.5, 2.0, 0.5, 0, 0, yaw), (1.0, 0.4, 1.0))
    cells = gazebo.collision_cells(gazebo.load_world(_world_file(tmp_path, body)), GRID)
    u, v = np.meshgrid(np.linspace(-0.4999, 0.4999, 101), np.linspace(-0.1999, 0.1999, 41))
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.stack([2.5 + c * u - s * v, 2.0 + s * u + c * v], -1).reshape(-1, 2)
    rc = GRID.world_to_cell(pts)
    assert np.all(cells.collidable[rc[:, 0], rc[:, 1]])
    # a solid seen whole: its laser cross-section (interior filled) is all of it
    assert np.array_equal(cells.collidable, cells.laser_visible)
    area = cells.collidable.sum() * RES**2
    assert 0.4 < area < 0.4 + 2 * (1.0 + 0.4) * 2 * RES  # the box plus at most a cell ring


def test_a_sphere_resting_on_the_floor(tmp_path: Path) -> None:
    body = (
        f'<model name="ball">{_pose((2.5, 2.0, 0.31, 0, 0, 0))}<link name="l"><collision name="c">'
        "<geometry><sphere><radius>0.31</radius></sphere></geometry></collision></link></model>"
    )
    cells = gazebo.collision_cells(gazebo.load_world(_world_file(tmp_path, body)), GRID)
    x0, x1, y0, y1 = _cells_box(cells.collidable)
    assert (x0, x1, y0, y1) == pytest.approx((2.15, 2.85, 1.65, 2.35), abs=1e-9)
    # at 0.30 m the ball is 0.3098 m in radius: seen (nearly) whole
    assert not (cells.laser_visible & ~cells.collidable).any()
    assert cells.laser_visible.sum() >= 0.95 * cells.collidable.sum()


# --------------------------------------------------------------------------- meshes


def test_a_mesh_is_placed_by_node_transform_units_and_the_sdf_pose_chain(tmp_path: Path) -> None:
    """A 20 x 40 x 50 cm box in a centimetre DAE, turned 90 degrees and moved 1 m by its node,
    in a model whose link and collision are posed, included with a pose turned 90 degrees."""
    verts = _box_vertices(-10, 10, -20, 20, 0, 50)  # centimetres
    node = '<translate sid="t">100 0 0</translate><rotate sid="r">0 0 1 90</rotate>'
    models = tmp_path / "models"
    _model_dir(
        models,
        "crate",
        _mesh_link(
            "model://crate/meshes/crate_collision.DAE",
            link_pose=(0.5, 0, 0, 0, 0, 0),
            col_pose=(0, 0, 0.2, 0, 0, 0),
        ),
        {"meshes/crate_collision.DAE": _dae(verts, node=node, unit=0.01)},
    )
    include = f"<include><uri>model://crate</uri>{_pose((2, 1, 0, 0, 0, math.pi / 2))}</include>"
    world = gazebo.load_world(_world_file(tmp_path, include), [models])
    (col,) = world.collisions
    assert col.name == "crate::link::collision" and col.geometry == "mesh"
    assert col.source.endswith("crate_collision.DAE")
    # mesh frame: x 0.8..1.2, y -0.1..0.1, z 0..0.5; collision +0.2 z; link +0.5 x;
    # include: yaw 90 then (2, 1): x' = 2 - y, y' = 1 + x
    lo, hi = world.bounds()
    assert lo == pytest.approx((1.9, 2.3, 0.2), abs=1e-9)
    assert hi == pytest.approx((2.1, 2.7, 0.7), abs=1e-9)
    cells = gazebo.collision_cells(world, GRID)
    assert _cells_box(cells.collidable) == pytest.approx((1.9, 2.1, 2.3, 2.7), abs=1e-9)
    assert cells.collidable.sum() == 4 * 8
    assert np.array_equal(cells.collidable, cells.laser_visible)  # a closed solid at 0.30 m


@pytest.mark.parametrize(("z", "collidable", "seen"), [(0.4, True, False), (1.2, False, False)])
def test_a_mesh_within_the_band_is_collidable_and_one_above_it_is_not(
    tmp_path: Path, z: float, collidable: bool, seen: bool
) -> None:
    """A 30 cm mesh box hung at ``z`` (a wall cabinet): below the 1.1 m top it is hit, and
    the 0.30 m laser passes under it."""
    verts = _box_vertices(-0.3, 0.3, -0.2, 0.2, 0.0, 0.3)
    models = tmp_path / "models"
    _model_dir(
        models,
        "cabinet",
        _mesh_link("model://cabinet/meshes/c.dae"),
        {"meshes/c.dae": _dae(verts, primitive="triangles")},
    )
    include = f"<include><uri>model://cabinet</uri>{_pose((2.5, 2.0, z, 0, 0, 0))}</include>"
    cells = gazebo.collision_cells(
        gazebo.load_world(_world_file(tmp_path, include), [models]), GRID
    )
    assert cells.collidable.any() == collidable
    assert cells.laser_visible.any() == seen
    if collidable:
        assert _cells_box(cells.collidable) == pytest.approx((2.2, 2.8, 1.8, 2.2), abs=1e-9)


def test_collada_matrix_scale_and_up_axis(tmp_path: Path) -> None:
    verts = _box_vertices(0, 1, 0, 2, 0, 3)
    m = "1 0 0 0.5  0 2 0 0  0 0 1 0  0 0 0 1"  # row-major: scale y by 2, move x by 0.5
    p = tmp_path / "m.dae"
    p.write_text(_dae(verts, node=f"<matrix>{m}</matrix>", unit=None))
    t = gazebo.load_collada(p)
    assert t.shape == (12, 3, 3)  # six quads fanned into triangles
    assert t.reshape(-1, 3).min(0) == pytest.approx((0.5, 0, 0))
    assert t.reshape(-1, 3).max(0) == pytest.approx((1.5, 4, 3))
    p.write_text(_dae(verts, unit=0.1, up="Y_UP"))  # y is up: (x, y, z) -> (x, -z, y)
    t = gazebo.load_collada(p)
    assert t.reshape(-1, 3).min(0) == pytest.approx((0, -0.3, 0))
    assert t.reshape(-1, 3).max(0) == pytest.approx((0.1, 0, 0.2))


def _stl_binary(tri: np.ndarray) -> bytes:
    out = bytearray(b"solid binary header padded to 80 bytes".ljust(80, b" "))
    out += struct.pack("<I", len(tri))
    for t in tri:
        out += struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0)
    return bytes(out)


def _stl_ascii(tri: np.ndarray) -> str:
    facets = "".join(
        "facet normal 0 0 0\n outer loop\n"
        + "".join(f"  vertex {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in t)
        + " endloop\nendfacet\n"
        for t in tri
    )
    return f"solid box\n{facets}endsolid box\n"


@pytest.mark.parametrize("kind", ["binary", "ascii"])
def test_stl_meshes_binary_and_ascii(tmp_path: Path, kind: str) -> None:
    tri = gazebo.box_triangles((0.4, 0.2, 0.6)) + np.array([0.0, 0.0, 0.3])
    content = _stl_binary(tri) if kind == "binary" else _stl_ascii(tri)
    models = tmp_path / "models"
    _model_dir(
        models, "bin", _mesh_link("meshes/bin.stl", scale=(2, 1, 1)), {"meshes/bin.stl": content}
    )
    assert gazebo.load_stl(models / "bin" / "meshes" / "bin.stl") == pytest.approx(tri, abs=1e-6)
    include = f"<include><uri>model://bin</uri>{_pose((1, 1, 0, 0, 0, 0))}</include>"
    cells = gazebo.collision_cells(
        gazebo.load_world(_world_file(tmp_path, include), [models]), GRID
    )
    # <scale> 2 1 1 doubles x: 0.8 x 0.2 m at (1, 1)
    assert _cells_box(cells.collidable) == pytest.approx((0.6, 1.4, 0.9, 1.1), abs=1e-6)


def test_a_file_uri_resolves_against_the_search_roots(tmp_path: Path) -> None:
    """file://models/NAME/... as the AWS worlds write it, resolved against the checkout."""
    verts = _box_vertices(-0.1, 0.1, -0.1, 0.1, 0.0, 0.5)
    models = tmp_path / "models"
    _model_dir(
        models, "post", _mesh_link("file://models/post/meshes/p.dae"), {"meshes/p.dae": _dae(verts)}
    )
    body = f'<model name="m1">{_pose((1, 1, 0, 0, 0, 0))}<include><uri>model://post</uri></include></model>'
    world = gazebo.load_world(_world_file(tmp_path, body), [models], search_roots=[tmp_path])
    assert [c.name for c in world.collisions] == ["m1::post::link::collision"]
    assert world.bounds()[0] == pytest.approx((0.9, 0.9, 0.0))


# --------------------------------------------------------------------------- cross-sections


def test_cross_section_loops_close_over_rounding_and_short_gaps() -> None:
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    loop = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)
    seg, loose = gazebo.closed_loops(loop)
    assert len(seg) == 4 and loose == 0
    nudged = loop.copy()
    nudged[1, 0] += 1e-9  # rounding: the same point
    assert gazebo.closed_loops(nudged)[1] == 0
    gap = np.array([[[0, 0], [1, 0]], [[1, 0], [1, 1]], [[1, 1], [0, 1]], [[0, 1], [0, 0.2]]])
    seg, loose = gazebo.closed_loops(gap, max_gap=0.3)  # 0.2 m missing: a wall end face
    assert loose == 0 and len(seg) == 5
    seg, loose = gazebo.closed_loops(gap, max_gap=0.1)
    assert loose == 2 and len(seg) == 0
    out = np.zeros((20, 20), bool)
    gazebo._even_odd(out, gazebo.closed_loops(gap)[0] * 0.5 + 0.25, 0.05)
    assert out.sum() == 100  # the 0.5 m square's 10 x 10 cell centres


def test_an_open_sheet_marks_its_cells_but_fills_nothing() -> None:
    """A single vertical pane (two triangles): a surface, not a solid."""
    quad = np.array([[1.0, 1.02, 0.0], [3.0, 1.02, 0.0], [3.0, 1.02, 1.0], [1.0, 1.02, 1.0]])
    tri = np.array([quad[[0, 1, 2]], quad[[0, 2, 3]]])
    cells = gazebo.collision_cells([gazebo.Collision("pane", "mesh", tri, True, "x")], GRID)
    assert cells.open_sections == ("pane",)
    assert cells.collidable.sum() == 40 and _cells_box(cells.collidable) == pytest.approx(
        (1.0, 3.0, 1.0, 1.05)
    )
    assert np.array_equal(cells.laser_visible, cells.laser_outline)
    assert np.array_equal(cells.laser_visible, cells.collidable)
    # on a cell boundary it touches the cells on both sides but meets neither
    on_line = tri.copy()
    on_line[..., 1] = 1.0
    assert not gazebo.collision_cells(
        [gazebo.Collision("p", "mesh", on_line, True, "x")], GRID
    ).collidable.any()


# --------------------------------------------------------------------------- ground truth


def test_truth_labels_equal_the_project_ground_truth_for_the_same_boxes(tmp_path: Path) -> None:
    """Walls, a cabinet and a hidden table top on square legs: the SDF world labelled by
    sims.gazebo equals sims.ground_truth.collision_labels of the same parts."""
    w, h, t = 5.0, 4.0, 0.1
    legs = [(3.05, 1.05), (3.95, 1.05), (3.05, 1.95), (3.95, 1.95)]
    body = _walls(w, h, t) + _box_model("cabinet", (1.0, 3.0, 0.5, 0, 0, 0), (0.6, 0.6, 1.0))
    body += _box_model("top", (3.5, 1.5, 0.725, 0, 0, 0), (1.0, 1.0, 0.05))
    body += "".join(
        _box_model(f"leg{i}", (x, y, 0.35, 0, 0, 0), (0.04, 0.04, 0.7))
        for i, (x, y) in enumerate(legs)
    )
    parts = [
        part_box("wall_s", w / 2, t / 2, w, t, 0, 2.5),
        part_box("wall_n", w / 2, h - t / 2, w, t, 0, 2.5),
        part_box("wall_w", t / 2, h / 2, t, h - 2 * t, 0, 2.5),
        part_box("wall_e", w - t / 2, h / 2, t, h - 2 * t, 0, 2.5),
    ]
    items = [
        Item("cabinet", (0, 0, 0), [part_box("c", 1.0, 3.0, 0.6, 0.6, 0.0, 1.0)]),
        Item(
            "table",
            (0, 0, 0),
            [part_box("top", 3.5, 1.5, 1.0, 1.0, 0.7, 0.75)]
            + [part_box(f"leg{i}", x, y, 0.04, 0.04, 0.0, 0.7) for i, (x, y) in enumerate(legs)],
        ),
    ]
    sim_world = World("gt", "office", 0, w, h, parts[:4], items, (1.0, 1.0))
    info = world_grid(sim_world, RES)
    expected = collision_labels(sim_world, info)

    cells = gazebo.collision_cells(gazebo.load_world(_world_file(tmp_path, body)), info)
    got = gazebo.truth_labels(cells.collidable, info, (1.0, 1.0))
    assert np.array_equal(got, expected)
    assert set(np.unique(got)) == {COLLISION, FREE, IGNORE}
    # the table top's border is a collision the laser cannot see; its legs it can
    assert got[tuple(info.world_to_cell(np.array([[3.5, 1.025]]))[0])] == COLLISION
    assert _at(cells.hidden, 3.5, 1.025, info)
    assert _at(cells.laser_visible, 3.05, 1.05, info)
    with pytest.raises(ScenarioError, match="cannot stand there"):
        gazebo.truth_labels(cells.collidable, info, (1.0, 3.0))  # inside the cabinet


# --------------------------------------------------------------------------- alignment


def test_translation_search_finds_a_known_map_offset(tmp_path: Path) -> None:
    body = (
        _walls()
        + _table((1.5, 2.5, 0, 0, 0, 0.3))
        + _box_model("c", (3.7, 1.0, 0.5, 0, 0, 0.5), (0.6, 0.4, 1))
    )
    world = gazebo.load_world(_world_file(tmp_path, body))
    pad, dr, dc = 8, 3, -5
    outline = gazebo.section_cells(world.collisions, gazebo.padded_grid(GRID, pad))[0]
    occupied = outline[pad - dr : pad - dr + GRID.height, pad - dc : pad - dc + GRID.width]
    f1 = gazebo.translation_f1(occupied, outline, pad)
    assert f1.shape == (2 * pad + 1, 2 * pad + 1)
    assert np.unravel_index(np.argmax(f1), f1.shape) == (pad + dr, pad + dc)
    assert f1[pad + dr, pad + dc] == pytest.approx(1.0)
    # rasterised on the shifted grid, the world lands on the map's cells
    shifted = gazebo.section_cells(world.collisions, gazebo.shifted_grid(GRID, dr, dc))[0]
    assert np.array_equal(shifted, occupied)


# --------------------------------------------------------------------------- errors


def _one_line(e: pytest.ExceptionInfo, *names: str) -> None:
    msg = str(e.value)
    assert isinstance(e.value, NavstackError) and "\n" not in msg
    for n in names:
        assert n in msg, (n, msg)


def test_a_missing_model_names_the_world_file_and_the_model(tmp_path: Path) -> None:
    (tmp_path / "models").mkdir()
    wf = _world_file(tmp_path, "<include><uri>model://no_such_sofa</uri></include>")
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [tmp_path / "models"])
    _one_line(e, str(wf), "model://no_such_sofa")


def test_broken_files_give_one_line_errors_naming_the_file(tmp_path: Path) -> None:
    models = tmp_path / "models"
    d = _model_dir(
        models, "bad", _mesh_link("model://bad/meshes/b.dae"), {"meshes/b.dae": "<COLLADA><asset>"}
    )
    wf = _world_file(tmp_path, "<include><uri>model://bad</uri></include>")
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [models])
    _one_line(e, str(d / "meshes" / "b.dae"), "cannot parse")

    (d / "meshes" / "b.dae").unlink()
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [models])
    _one_line(e, str(d / "meshes" / "b.dae"), "not found")

    (d / "meshes" / "b.stl").write_bytes(b"\x00\x01 not an stl")
    (d / "model.sdf").write_text(
        f'<sdf version="1.6"><model name="bad">{_mesh_link("model://bad/meshes/b.stl")}</model></sdf>'
    )
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [models])
    _one_line(e, str(d / "meshes" / "b.stl"), "STL")

    (d / "model.sdf").write_text('<sdf version="1.6"><model name="bad"><link>')
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [models])
    _one_line(e, str(d / "model.sdf"), "line 1")

    wf.write_text(_sdf_world('<model name="m"><pose>1 2 x 0 0 0</pose></model>'))
    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(wf, [models])
    _one_line(e, str(wf), "<pose>")

    with pytest.raises(ScenarioError) as e:
        gazebo.load_world(tmp_path / "worlds" / "absent.world")
    _one_line(e, "absent.world", "not found")


# --------------------------------------------------------------------------- the experiment


def test_outside_check_writes_truth_and_finds_the_offset(tmp_path: Path, capsys) -> None:
    spec = importlib.util.spec_from_file_location(
        "outside_check", ROOT / "experiments" / "outside_check.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    checkout = tmp_path / "checkout"
    (checkout / "models").mkdir(parents=True)
    body = (
        _walls()
        + _table((3.0, 2.0, 0, 0, 0, 0))
        + _box_model("c", (1.0, 3.0, 0.5, 0, 0, 0), (0.6, 0.6, 1))
    )
    _world_file(checkout, body, "room.world")
    # a map that shows the world 2 rows up and 3 columns left, as a laser would
    world = gazebo.load_world(checkout / "worlds" / "room.world")
    info = GridInfo(RES, 120, 100, -0.5, -0.5)
    seen = gazebo.section_cells(world.collisions, gazebo.shifted_grid(info, 2, -3))[0]
    data = np.full(info.shape, np.nan, np.float32)
    data[1:-1, 1:-1] = 0.0
    data[seen] = 1.0
    save_map(OccupancyGrid(info=info, data=data), tmp_path / "map.yaml")

    out, results = tmp_path / "out" / "room", tmp_path / "results" / "room"
    argv = [
        "--world-dir", str(checkout), "--world", "worlds/room.world",
        "--map", str(tmp_path / "map.yaml"), "--free-point", "1.0", "1.0",
        "--out", str(out), "--results", str(results), "--search", "6", "--rotate", "0",
    ]  # fmt: skip
    assert mod.main(argv) == 0
    text = capsys.readouterr().out
    assert "room:" in text and "occupancy only" in text
    alignment = json.loads((out / "alignment.json").read_text())
    assert (alignment["best"]["dr"], alignment["best"]["dc"]) == (2, -3)
    assert (alignment["applied"]["dr"], alignment["applied"]["dc"]) == (2, -3)
    assert alignment["best"]["f1"] == pytest.approx(1.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["offset_applied_cells"] == [2, -3]
    assert metrics["hidden_collision_cells"] > 0 and metrics["occupancy_only"]["n_positive"] > 0
    truth = grid_to_labels(load_map(out / "truth.yaml"))
    hidden = load_map(out / "hidden.yaml")
    assert truth.shape == info.shape and hidden.occupied.sum() == metrics["hidden_cells"]
    assert metrics["collision_cells"] == int((truth == COLLISION).sum())
    # the table top's border (2 rows up, 3 columns left on the map): hidden collision
    r, c = info.world_to_cell(np.array([[3.0 - 0.15, 1.7 + 0.1 + 0.025]]))[0]
    assert truth[r, c] == COLLISION and hidden.occupied[r, c]
    assert sorted(p.name for p in results.iterdir()) == sorted(mod.SMALL_OUTPUTS)
    assert (out / "overlay.png").stat().st_size > 1000

    bad = list(argv)
    i = bad.index("--free-point")
    bad[i + 1 : i + 3] = ["1.0", "3.0"]  # inside the cabinet
    assert mod.main(bad) == 2
    assert "free-point" in capsys.readouterr().err


# --------------------------------------------------------------------------- rebuilt worlds


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _is_convex_ccw(poly: np.ndarray) -> bool:
    d0 = poly - np.roll(poly, 1, axis=0)
    d1 = np.roll(poly, -1, axis=0) - poly
    return bool(np.all(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0] > 0))


def _loop(pts) -> np.ndarray:
    pts = np.asarray(pts, float)
    return np.stack([pts, np.roll(pts, -1, axis=0)], axis=1)


def test_convex_pieces_fill_loops_by_the_even_odd_rule() -> None:
    outer = _loop([[0, 0], [2, 0], [2, 2], [0, 2]])
    hole = _loop([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]])
    pieces = gazebo.convex_pieces(np.concatenate([outer, hole]))
    assert all(_is_convex_ccw(p) for p in pieces)
    assert sum(_area(p) for p in pieces) == pytest.approx(4.0 - 1.0)
    assert len(pieces) == 4  # below, left, right, above the hole
    # a 32-gon is convex: one piece of 32 vertices
    a = np.arange(32) * 2 * np.pi / 32
    (circle,) = gazebo.convex_pieces(_loop(np.stack([np.cos(a), np.sin(a)], 1)))
    assert len(circle) == 32 and _area(circle) == pytest.approx(16 * math.sin(2 * np.pi / 32))
    # two squares overlapping in one loop set: the overlap is outside (even-odd), as
    # sims.gazebo's own fill has it; the pieces never overlap each other
    b = _loop([[1, 1], [3, 1], [3, 3], [1, 3]])
    pieces = gazebo.convex_pieces(np.concatenate([outer, b]))
    assert sum(_area(p) for p in pieces) == pytest.approx(4 + 4 - 2 * 1)
    centres = np.zeros((80, 80), bool)  # cells whose centre is inside
    gazebo._even_odd(centres, np.concatenate([outer, b]), 0.05)
    met = rasterize([Part("p", "polygon", tuple(map(tuple, p)), 0, 1) for p in pieces], GRID)
    assert np.array_equal(met[:80, :80] & centres, centres)  # ... the pieces meet them
    assert not (met[:80, :80] & ~gazebo.dilate(centres, 1)).any()  # and only their borders
    # crossing segments (a bow tie) are cut where they cross
    bow = _loop([[0, 0], [2, 2], [2, 0], [0, 2]])
    pieces = gazebo.convex_pieces(bow)
    assert all(_is_convex_ccw(p) for p in pieces)
    assert sum(_area(p) for p in pieces) == pytest.approx(2.0)


def _rebuild(tmp_path: Path, body: str, free_point, models=None):
    world = gazebo.load_world(_world_file(tmp_path, body), [models] if models else [])
    info = gazebo.rebuild_grid(world)
    return world, gazebo.rebuild_world(world, info, free_point, name="fixture")


def test_the_rebuilt_world_shows_the_laser_the_legs_and_not_the_table_top(tmp_path: Path) -> None:
    from sims.laser import Laser
    from sims.physics import Simulator
    from sims.robot import LaserSpec, RobotSpec

    _, rb = _rebuild(tmp_path, _table(), (2.0, 1.3))
    world = rb.world
    seen = [p for p in world.parts() if p.laser_visible(0.30)]
    hidden = [p for p in world.parts() if not p.laser_visible(0.30)]
    assert len(seen) == 4 and all(len(p.points) == 32 for p in seen)  # the legs, whole
    assert rb.counts["visible_pieces"] == 4 and rb.counts["hidden_rectangles"] == len(hidden)
    assert all(p.robot_collidable(0.0, 1.1) for p in world.parts())
    assert all(p.z_min > 0.30 for p in hidden)  # the top is above the laser
    # the world frame is the Gazebo frame moved by the offset; its grid is the rebuilt one's
    ox, oy = rb.offset
    assert world.free_point == pytest.approx((2.0 - ox, 1.3 - oy))
    assert world_grid(world, RES) == rb.grid()

    robot = RobotSpec(laser=LaserSpec(noise_std=0.0))
    laser = Laser(spec=robot.laser, rng=np.random.default_rng(0))
    x, y = 2.0 - ox, 1.3 - oy  # in front of the table, facing under its long side
    scan = laser.scan(Simulator(world=world, robot=robot), (x, y, math.pi / 2))
    pts = scan.hit_points() + np.array([ox, oy])
    legs = np.array([(2 + sx * 0.45, 2 + sy * 0.25) for sx in (1, -1) for sy in (1, -1)])
    d = np.linalg.norm(pts[:, None] - legs[None], axis=-1)
    assert np.all(d.min(axis=1) < 0.0205)  # every return is on a leg
    assert set(np.argmin(d, axis=1)) == {0, 1, 2, 3}  # and every leg is seen
    ahead = np.argmin(np.abs(scan.angles))
    assert not scan.hit[ahead]  # straight ahead, under the top: nothing


def test_the_rebuilt_ground_truth_equals_collision_cells(tmp_path: Path) -> None:
    """Walls, a turned table, a turned crate, a ball, a hung cabinet (hidden), an open pane and
    a mesh whose faces are all doubled: the rebuilt world's sims.ground_truth is
    collision_cells' collidable mask, and its laser sees collision_cells' laser-visible cells."""
    models = tmp_path / "models"
    verts = _box_vertices(-0.3, 0.3, -0.2, 0.2, 0.0, 0.3)
    _model_dir(
        models,
        "cabinet",
        _mesh_link("model://cabinet/meshes/c.dae"),
        {"meshes/c.dae": _dae(verts, primitive="triangles")},
    )
    tri = gazebo.box_triangles((0.4, 0.6, 0.8)) + np.array([0.0, 0.0, 0.4])
    _model_dir(
        models,
        "fridge",
        _mesh_link("meshes/f.stl"),
        {"meshes/f.stl": _stl_binary(np.concatenate([tri, tri[:, ::-1]]))},
    )
    quad = np.array([[0, 0, 0.0], [0.8, 0, 0.0], [0.8, 0, 1.0], [0, 0, 1.0]])
    _model_dir(
        models,
        "pane",
        _mesh_link("meshes/p.stl"),
        {"meshes/p.stl": _stl_binary(np.array([quad[[0, 1, 2]], quad[[0, 2, 3]]]))},
    )
    body = (
        _walls()
        + _table((3.3, 2.4, 0, 0, 0, 0.3))
        + _box_model("crate", (1.0, 1.0, 0.5, 0, 0, 0.5), (0.6, 0.4, 1.0))
        + f'<model name="ball">{_pose((1.0, 3.0, 0.31, 0, 0, 0))}<link name="l">'
        '<collision name="c"><geometry><sphere><radius>0.31</radius></sphere></geometry>'
        "</collision></link></model>"
        + f"<include><uri>model://cabinet</uri>{_pose((2.2, 3.5, 0.4, 0, 0, 0))}</include>"
        + f"<include><uri>model://fridge</uri>{_pose((4.4, 0.8, 0, 0, 0, 0.2))}</include>"
        + f"<include><uri>model://pane</uri>{_pose((1.9, 1.52, 0, 0, 0, 0))}</include>"
    )
    world, rb = _rebuild(tmp_path, body, (2.5, 1.0), models)
    # the laser cuts each quad (two triangles) in two segments: the pane's two, and the
    # fridge's four sides twice over (the even-odd rule leaves it no inside)
    assert rb.counts["sheet_strips"] == 2 + 2 * 8
    agreement = gazebo.rebuild_agreement(rb)
    assert agreement["collidable"]["equal"], agreement
    assert agreement["laser_visible"]["equal"], agreement
    assert agreement["labels_equal"]

    from sims.ground_truth import obstacle_cells

    cells = gazebo.collision_cells(world, rb.info)
    assert np.array_equal(obstacle_cells(rb.world, rb.grid()), cells.collidable)
    truth = gazebo.truth_labels(cells.collidable, rb.info, (2.5, 1.0))
    assert np.array_equal(collision_labels(rb.world, rb.grid()), truth)
    assert cells.hidden.any() and (truth == COLLISION).any()


def test_outside_check_navstack_mode_maps_the_rebuilt_world(tmp_path: Path, capsys) -> None:
    spec = importlib.util.spec_from_file_location(
        "outside_check", ROOT / "experiments" / "outside_check.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    checkout = tmp_path / "checkout"
    (checkout / "models").mkdir(parents=True)
    # wall faces and the cabinet's sides mid-cell: a laser map puts each on one cell
    body = (
        _walls(t=0.125)
        + _table((3.0, 2.0, 0, 0, 0, 0))
        + _box_model("c", (1.0, 3.0, 0.5, 0, 0, 0), (0.65, 0.65, 1))
    )
    _world_file(checkout, body, "room.world")
    out, results = tmp_path / "out" / "room", tmp_path / "results" / "room"
    argv = [
        "--map-source", "navstack", "--world-dir", str(checkout), "--world", "worlds/room.world",
        "--free-point", "1.0", "1.0", "--out", str(out), "--results", str(results),
        "--search", "4",
    ]  # fmt: skip
    assert mod.main(argv) == 0
    text = capsys.readouterr().out
    assert "navstack map" in text and "occupancy only" in text
    m = json.loads((out / "metrics_navstack.json").read_text())
    assert m["map_source"] == "navstack" and m["exploration"]["poses"] > 0
    assert m["rebuild_agreement"]["collidable"]["equal"] and m["rebuild_agreement"]["labels_equal"]
    best = m["alignment_check"]["best"]  # made in the world's own frame
    assert (best["dr"], best["dc"]) == (0, 0) and m["alignment_check"]["quadrants_agree"]
    o = m["occupancy_only"]
    assert o["n_positive"] > 0 and o["precision"] > 0.9 and 0.5 < o["recall"] < 1.0, o
    assert m["hidden_collision_cells"] > 0  # the table top's border: the laser cannot map it

    grid, truth_grid, hidden = (
        load_map(out / f) for f in ("map.yaml", "truth.yaml", "hidden.yaml")
    )
    assert grid.info == truth_grid.info == hidden.info  # one grid
    truth = grid_to_labels(truth_grid)
    assert m["collision_cells"] == int((truth == COLLISION).sum())
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):  # every leg is mapped
        x, y = 3.0 + sx * 0.45, 2.0 + sy * 0.25  # on a cell corner: in one of four cells
        near = np.array([[x + dx, y + dy] for dx in (-0.01, 0.01) for dy in (-0.01, 0.01)])
        rc = grid.info.world_to_cell(near)
        assert grid.occupied[rc[:, 0], rc[:, 1]].any(), (x, y)
    edge = grid.info.world_to_cell(np.array([[3.0, 1.725]]))[0]  # the top's border, mid-side
    assert truth[tuple(edge)] == COLLISION and hidden.occupied[tuple(edge)]
    assert not grid.occupied[tuple(edge)]  # ... hidden from the laser, so not on the map
    assert sorted(p.name for p in results.iterdir()) == sorted(mod.NAVSTACK_OUTPUTS)
    assert (out / "overlay_navstack.png").stat().st_size > 1000

    first = (out / "map.pgm").read_bytes()
    assert mod.main(argv) == 0  # seeded: the same map again
    assert (out / "map.pgm").read_bytes() == first
    capsys.readouterr()
    with pytest.raises(SystemExit):
        mod.main([a for a in argv if a not in ("--map-source", "navstack")])  # repo needs --map
