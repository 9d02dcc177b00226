"""Work cell files: parsing into SI records, the closest-point geometry against brute-force
sampling, surface distance and normal against finite differences, and one-line errors that name
the field and the value."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.cell import (
    Box,
    Capsule,
    CellFileError,
    ObstacleKind,
    Sphere,
    SurfaceKind,
    load_cell,
    parse_cell,
)

FULL = """
[cell]
description = "everything once"

[[obstacle]]
name = "ball"
kind = "sphere"
center = [600.0, 0.0, 400.0]
radius = 80.0

[[obstacle]]
name = "crate"
kind = "box"
center = [0.0, 500.0, 100.0]
size = [200.0, 100.0, 50.0]
zyz_deg = [30.0, 20.0, 0.0]

[[obstacle]]
name = "post"
kind = "capsule"
a = [-300.0, -300.0, 0.0]
b = [-300.0, -300.0, 800.0]
radius = 40.0

[[surface]]
name = "table"
kind = "plane"
point = [500.0, 0.0, 200.0]
normal = [0.0, 0.0, 2.0]
stiffness = 2.0e5
damping = 500.0
friction = 0.2

[[surface]]
name = "ring"
kind = "circle"
center = [700.0, 0.0]
radius = 300.0
material = "outside"
stiffness = 1.0e5
damping = 100.0

[[surface]]
name = "edge"
kind = "line"
point = [0.0, 100.0, 0.0]
direction = [1.0, 0.0]
stiffness = 1.0e5
damping = 0.0

[contact]
surface = "ring"
profile = [[0.0, 10.0], [1.0, 30.0], [2.0, 30.0]]
"""


@pytest.fixture(scope="module")
def cell():
    return parse_cell(FULL, "full.cell.toml")


def test_values_are_si_in_the_base_frame(cell):
    ball, crate, post = cell.obstacles
    assert isinstance(ball, Sphere) and ball.kind is ObstacleKind.SPHERE
    np.testing.assert_allclose(ball.center, [0.6, 0.0, 0.4])
    assert ball.radius == pytest.approx(0.08)
    assert isinstance(crate, Box)
    np.testing.assert_allclose(crate.half, [0.1, 0.05, 0.025])
    np.testing.assert_allclose(crate.rotation @ crate.rotation.T, np.eye(3), atol=1e-12)
    assert isinstance(post, Capsule) and post.radius == pytest.approx(0.04)
    table, ring, edge = cell.surfaces
    assert table.kind is SurfaceKind.PLANE
    np.testing.assert_allclose(table.normal, [0, 0, 1])  # normalised
    assert (table.stiffness, table.damping, table.friction) == (2.0e5, 500.0, 0.2)
    assert ring.kind is SurfaceKind.CIRCLE and ring.radius == pytest.approx(0.3)
    assert ring.friction == 0.0  # default
    np.testing.assert_allclose(edge.normal, [0, 1, 0])  # left of +x: material at y < 0.1
    assert cell.contact_surface is ring
    assert cell.description == "everything once"


def test_force_profile_is_piecewise_linear_and_held(cell):
    lam = cell.contact.at
    assert lam(-1.0) == 10.0 and lam(0.5) == pytest.approx(20.0) and lam(5.0) == 30.0


def _box_gap(box, p):
    local = (p - box.center) @ box.rotation
    return np.linalg.norm(local - np.clip(local, -box.half, box.half), axis=1)


def test_segment_distances_match_dense_sampling(cell):
    ball, crate, post = cell.obstacles
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    for _ in range(20):
        a, b = rng.uniform(-0.8, 0.8, 3), rng.uniform(-0.8, 0.8, 3)
        seg = a + t * (b - a)
        d, p, q = ball.distance_to_segment(a, b)
        expect = np.min(np.linalg.norm(seg - ball.center, axis=1)) - ball.radius
        assert d == pytest.approx(expect, abs=1e-6)
        assert np.linalg.norm(q - ball.center) == pytest.approx(ball.radius)
        d, p, q = crate.distance_to_segment(a, b)
        assert d == pytest.approx(max(np.min(_box_gap(crate, seg)), 0.0), abs=1e-6)
        assert np.linalg.norm(p - q) == pytest.approx(d, abs=1e-9)
        d, p, q = post.distance_to_segment(a, b)
        # each segment sample's distance to the capsule's axis (exact point-segment formula)
        u = post.b - post.a
        s = np.clip((seg - post.a) @ u / (u @ u), 0, 1)[:, None]
        expect = np.min(np.linalg.norm(seg - (post.a + s * u), axis=1)) - post.radius
        assert d == pytest.approx(expect, abs=1e-6)


def test_surface_normal_is_the_gradient_of_the_signed_distance(cell):
    rng = np.random.default_rng(5)
    h = 1e-6
    for surface in cell.surfaces:
        for _ in range(10):
            p = rng.uniform(-0.5, 1.0, 3)
            grad = np.array([(surface.distance(p + h * e) - surface.distance(p - h * e)) / (2 * h)
                             for e in np.eye(3)])
            np.testing.assert_allclose(surface.normal_at(p), grad, atol=1e-6)
    ring = cell.surface("ring")
    # material outside the circle: the centre is free (positive), far away is inside material
    assert ring.distance(np.array([0.7, 0.0, 0.0])) == pytest.approx(0.3)
    assert ring.distance(np.array([1.2, 0.0, 0.0])) == pytest.approx(-0.2)


def test_curvature_term_is_the_second_derivative_along_a_path(cell):
    ring = cell.surface("ring")
    p0, v = np.array([0.8, 0.1, 0.0]), np.array([0.3, -0.2, 0.1])
    h = 1e-4
    second = (ring.distance(p0 + h * v) - 2 * ring.distance(p0) + ring.distance(p0 - h * v)) / h**2
    assert ring.curvature_term(p0, v) == pytest.approx(second, rel=1e-4)
    assert cell.surface("table").curvature_term(p0, v) == 0.0


BAD = [
    ('[[obstacle]]\nname="x"\nkind="cone"\n', "obstacle[1].kind", "'cone'"),
    ('[[obstacle]]\nname="x"\nkind="sphere"\ncenter=[0,0,0]\nradius=-5\n',
     "obstacle[1].radius", "-5"),
    ('[[obstacle]]\nname="x"\nkind="sphere"\ncenter=[0,0]\nradius=5\n',
     "obstacle[1].center", "[0, 0]"),
    ('[[obstacle]]\nname="x"\nkind="box"\ncenter=[0,0,0]\nsize=[1,0,1]\n',
     "obstacle[1].size", "[1.0, 0.0, 1.0]"),
    ('[[obstacle]]\nname="x"\nkind="sphere"\ncenter=[0,0,0]\nradius=5\ncolour="red"\n',
     "obstacle[1].colour", "unknown field"),
    ('[[surface]]\nname="p"\nkind="plane"\npoint=[0,0,0]\nnormal=[0,0,0]\nstiffness=1\n'
     'damping=0\n', "surface[1].normal", "[0.0, 0.0, 0.0]"),
    ('[[surface]]\nname="p"\nkind="plane"\npoint=[0,0,0]\nnormal=[0,0,1]\nstiffness="hard"\n'
     'damping=0\n', "surface[1].stiffness", "'hard'"),
    ('[[surface]]\nname="c"\nkind="circle"\ncenter=[0,0]\nradius=1\nmaterial="both"\n'
     'stiffness=1\ndamping=0\n', "surface[1].material", "'both'"),
    ('[contact]\nsurface="nowhere"\nforce=3\n', "contact.surface", "'nowhere'"),
    ('[[surface]]\nname="p"\nkind="plane"\npoint=[0,0,0]\nnormal=[0,0,1]\nstiffness=1\n'
     'damping=0\n[contact]\nsurface="p"\nprofile=[[0,1],[0,2]]\n', "contact.profile[1]", "[0, 2]"),
    ('[[obstacle]]\nname="x"\nkind="sphere"\ncenter=[0,0,0]\nradius=5\n'
     '[[obstacle]]\nname="x"\nkind="sphere"\ncenter=[0,0,0]\nradius=5\n',
     "obstacle[2].name", "'x'"),
    ("[[obstacle]\n", "not valid TOML", ""),
]


@pytest.mark.parametrize(("text", "where", "value"), BAD)
def test_bad_files_name_the_field_and_the_value(text, where, value):
    with pytest.raises(CellFileError) as info:
        parse_cell(text, "bad.cell.toml")
    message = str(info.value)
    assert message.startswith("bad.cell.toml: ")
    assert where in message and value in message
    assert "\n" not in message


def test_load_cell_reads_a_file_and_reports_a_missing_one(tmp_path):
    path = tmp_path / "c.cell.toml"
    path.write_text(FULL, encoding="utf-8")
    assert len(load_cell(path).obstacles) == 3
    with pytest.raises(CellFileError, match="cannot read cell file"):
        load_cell(tmp_path / "missing.cell.toml")
