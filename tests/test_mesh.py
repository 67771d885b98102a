"""Specification of isa_data.mesh: closed surfaces, voxel meshes, images, selection, CLI, render."""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from isa_data import io
from isa_data.cli import main
from isa_data.mesh import (
    coarsen,
    crop,
    export_mesh,
    keep_voids,
    phase_field,
    read_vti,
    reduced_surface_from_field,
    render_core,
    surface_from_field,
    surface_mesh,
    taubin_smooth,
    void_labels,
    voxel_mesh,
    write_surface,
    write_volume,
    write_vti,
)
from isa_data.schema import voxel_dataset


def sample(void, mask=None, step=(0.4, 0.5, 0.5), origin=(0.0, -3.0, -3.0)):
    void = np.asarray(void, bool)
    mask = np.ones_like(void) if mask is None else np.asarray(mask, bool)
    coords = [o + s * np.arange(n) for o, s, n in zip(origin, step, void.shape, strict=True)]
    return voxel_dataset(void, mask, z=coords[0], y=coords[1], x=coords[2])


def ball(radius, pad=2):
    n = 2 * radius + 1 + 2 * pad
    c = np.arange(n) - (n - 1) / 2
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return x * x + y * y + z * z <= radius * radius


def as_trimesh(m):
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


# ---------------------------------------------------------------- surfaces


@pytest.mark.parametrize("shape", [(1, 1, 1), (2, 3, 4), (5, 3, 7)])
def test_box_surface_matches_the_chamfered_box_formulas(shape):
    # A box of a x b x c points: faces half a step outside, 45-degree chamfers on edges,
    # corner triangles. Exact: V = abc - (a+b+c)/2 + 2/3 and the area below.
    h = 0.5
    field = np.zeros(tuple(s + 4 for s in shape), bool)
    field[2 : 2 + shape[0], 2 : 2 + shape[1], 2 : 2 + shape[2]] = True
    m = surface_from_field(field, spacing_zyx=(h, h, h))
    a, b, c = shape
    volume = a * b * c - (a + b + c) / 2 + 2 / 3
    area = (
        2 * ((a - 1) * (b - 1) + (b - 1) * (c - 1) + (c - 1) * (a - 1))
        + 2 * math.sqrt(2) * (a + b + c - 3)
        + math.sqrt(3)
    )
    assert m.is_closed()
    assert m.volume == pytest.approx(volume * h**3, rel=1e-12)
    assert m.area == pytest.approx(area * h**2, rel=1e-12)


@pytest.mark.parametrize("radius", [6, 10])
def test_sphere_volume_and_area_against_the_analytic_sphere(radius):
    # Documented tolerances: volume within 3 % of 4/3 pi R^3 and within 2 % of the
    # voxel volume; raw area 0-12 % above 4 pi R^2 (staircase), within 3.5 % after
    # 10 Taubin iterations, which also keep the volume within 3 %.
    h = 0.4
    field = ball(radius)
    m = surface_from_field(field, spacing_zyx=(h, h, h))
    exact_v, exact_a = 4 / 3 * math.pi * (radius * h) ** 3, 4 * math.pi * (radius * h) ** 2
    t = as_trimesh(m)
    assert m.is_closed() and t.is_watertight and t.is_winding_consistent
    assert m.volume == pytest.approx(t.volume, rel=1e-9)
    assert m.volume == pytest.approx(exact_v, rel=0.03)
    assert m.volume == pytest.approx(field.sum() * h**3, rel=0.02)
    assert 1.0 <= m.area / exact_a <= 1.12
    s = taubin_smooth(m, 10)
    assert s.is_closed()
    assert s.area == pytest.approx(exact_a, rel=0.035)
    assert s.volume == pytest.approx(exact_v, rel=0.03)


@pytest.mark.parametrize(
    ("keep", "tol_v", "tol_a"), [(0.5, 0.02, 0.02), (0.25, 0.08, 0.05), (0.1, 0.12, 0.08)]
)
def test_decimation_keeps_the_sphere_closed_and_close(keep, tol_v, tol_a):
    # Decimation by resampling: about `keep` of the triangles (within 25 %), closed;
    # documented tolerances against the analytic sphere of 12 grid steps: volume 2 %,
    # 8 %, 12 % and area 2 %, 5 %, 8 % at keep = 0.5, 0.25, 0.1 (coarser grids round
    # the sphere off and shrink it).
    h, radius = 0.4, 12
    field = ball(radius)
    full = surface_from_field(field, spacing_zyx=(h, h, h))
    d = reduced_surface_from_field(field, keep, spacing_zyx=(h, h, h), origin_zyx=(1.0, 2.0, 3.0))
    t = as_trimesh(d)
    assert d.is_closed() and t.is_watertight and t.is_winding_consistent
    assert d.n_faces / full.n_faces == pytest.approx(keep, rel=0.25)
    assert d.volume == pytest.approx(4 / 3 * math.pi * (radius * h) ** 3, rel=tol_v)
    assert d.area == pytest.approx(4 * math.pi * (radius * h) ** 2, rel=tol_a)
    centre = (field.shape[0] - 1) / 2 * h
    np.testing.assert_allclose(t.center_mass, [3 + centre, 2 + centre, 1 + centre], atol=1e-3)
    with pytest.raises(ValueError, match="decimate fraction"):
        reduced_surface_from_field(field, 0.0)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    fraction=st.floats(0.2, 0.8),
    keep=st.floats(0.05, 0.9),
)
def test_decimated_random_fields_stay_closed(seed, fraction, keep):
    field = np.random.default_rng(seed).random((12, 10, 11)) < fraction
    try:
        d = reduced_surface_from_field(field, keep, spacing_zyx=(0.4, 0.5, 0.3))
    except ValueError as exc:  # allowed only when the coarse grid loses the whole phase
        assert "removes the whole phase" in str(exc)
        return
    t = as_trimesh(d)
    assert d.is_closed() and t.is_watertight and t.is_winding_consistent and d.volume > 0


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    fraction=st.floats(0.1, 0.9),
    shape=st.tuples(st.integers(1, 7), st.integers(1, 7), st.integers(1, 7)),
    engine=st.sampled_from(["isa_data", "skimage"]),
)
def test_random_fields_give_closed_outward_surfaces(seed, fraction, shape, engine):
    field = np.random.default_rng(seed).random(shape) < fraction
    if not field.any():
        field[0, 0, 0] = True
    m = surface_from_field(field, spacing_zyx=(0.4, 0.5, 0.3), engine=engine)
    t = as_trimesh(m)
    assert m.is_closed()
    assert t.is_watertight and t.is_winding_consistent
    assert m.volume > 0 and m.volume == pytest.approx(t.volume, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), fraction=st.floats(0.1, 0.9))
def test_surface_topology_is_that_of_6_connected_phase(seed, fraction):
    # Diagonal contacts separate the phase (as the 6-connected void labelling does); the
    # complement joins across face diagonals only (18-connected), so the closed pieces are one
    # per phase component plus one per enclosed cavity of the complement.
    import cc3d

    field = np.random.default_rng(seed).random((6, 7, 8)) < fraction
    if not field.any():
        field[2, 2, 2] = True
    m = surface_from_field(field)
    pieces = len(as_trimesh(m).split(only_watertight=False))
    n_phase = cc3d.connected_components(field, connectivity=6).max()
    n_rest = cc3d.connected_components(~np.pad(field, 1), connectivity=18).max()
    assert pieces == n_phase + n_rest - 1


def test_engines_share_vertices_and_agree_on_volume_and_area():
    from scipy import ndimage

    rng = np.random.default_rng(5)
    field = ndimage.gaussian_filter(rng.random((24, 24, 24)), 1.5) > 0.5  # blobs and tunnels
    ours = surface_from_field(field, spacing_zyx=(0.4, 0.5, 0.5))
    ref = surface_from_field(field, spacing_zyx=(0.4, 0.5, 0.5), engine="skimage")
    np.testing.assert_array_equal(
        np.unique(ours.vertices.round(9), axis=0), np.unique(ref.vertices.round(9), axis=0)
    )
    # They differ only in how a few non-planar polygons are split into triangles.
    assert ours.volume == pytest.approx(ref.volume, rel=0.01)
    assert ours.area == pytest.approx(ref.area, rel=0.01)
    one = surface_from_field(field, threads=1)
    three = surface_from_field(field, threads=3)
    np.testing.assert_array_equal(one.faces, three.faces)
    np.testing.assert_array_equal(one.vertices, three.vertices)
    with pytest.raises(ValueError, match="engine"):
        surface_from_field(field, engine="vtk")


@pytest.mark.parametrize("seed", [0, 1])
def test_void_surface_against_the_analysis_surface_and_voxel_volume(seed):
    # Blobby voids (12 to 33 % of the window, away from the edge) on a 0.4 x 0.5 x 0.5 mm
    # grid. Documented tolerances: the raw marching-cubes area is 0 to 20 % above the
    # Crofton estimate of isa_data.analysis (the staircase); after 10 Taubin iterations
    # it is within 7 %; the enclosed volume is within 3 % of the voxel volume.
    from scipy import ndimage

    from isa_data.analysis.surface import surface_area

    rng = np.random.default_rng(seed)
    void = np.zeros((40, 40, 40), bool)
    void[3:-3, 3:-3, 3:-3] = ndimage.gaussian_filter(rng.random((34, 34, 34)), 2.5) > 0.5
    ds = sample(void)
    crofton = surface_area(void, np.ones_like(void), (0.4, 0.5, 0.5)).area
    raw = surface_mesh(ds, "void")
    smooth = surface_mesh(ds, "void", smooth=10)
    assert 1.0 <= raw.area / crofton <= 1.2
    assert smooth.area == pytest.approx(crofton, rel=0.07)
    assert raw.volume == pytest.approx(void.sum() * 0.1, rel=0.03)
    assert smooth.volume == pytest.approx(void.sum() * 0.1, rel=0.03)


def test_taubin_matches_a_sparse_matrix_reference():
    import scipy.sparse as sp

    m = surface_from_field(np.random.default_rng(0).random((8, 9, 10)) < 0.4)
    n, f = len(m.vertices), m.faces
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    adj = sp.csr_matrix((np.ones(i.size), (i, j)), shape=(n, n))
    adj.data[:] = 1.0  # distinct neighbours, whatever the duplicates summed to
    walk = sp.diags(1.0 / np.asarray(adj.sum(axis=1)).ravel()) @ adj
    v = m.vertices.copy()
    for _ in range(7):
        v += 0.5 * (walk @ v - v)
        v += -0.53 * (walk @ v - v)
    s = taubin_smooth(m, 7)
    np.testing.assert_allclose(s.vertices, v, atol=1e-12)
    assert s.is_closed()
    with pytest.raises(ValueError, match="iterations"):
        taubin_smooth(m, -1)


def test_surface_scales_with_spacing_and_moves_with_origin():
    field = np.random.default_rng(3).random((5, 6, 7)) < 0.5
    unit = surface_from_field(field)
    m = surface_from_field(field, spacing_zyx=(0.4, 0.5, 0.25), origin_zyx=(1.0, -2.0, 3.0))
    expected = unit.vertices * [0.25, 0.5, 0.4] + [3.0, -2.0, 1.0]
    np.testing.assert_allclose(m.vertices, expected)
    assert m.volume == pytest.approx(unit.volume * 0.4 * 0.5 * 0.25)


def test_matter_around_a_cavity_is_the_outer_box_minus_the_cavity():
    void = np.zeros((8, 9, 10), bool)
    void[3:5, 3:6, 4:7] = True  # 2 x 3 x 3 cavity away from every border
    ds = sample(void, step=(1.0, 1.0, 1.0))
    matter = surface_mesh(ds, "matter")
    cavity = surface_mesh(ds, "void")

    def box(a, b, c):
        return a * b * c - (a + b + c) / 2 + 2 / 3

    assert matter.is_closed() and cavity.is_closed()
    assert cavity.volume == pytest.approx(box(2, 3, 3))
    assert matter.volume == pytest.approx(box(8, 9, 10) - box(2, 3, 3))


def test_outside_the_mask_is_neither_phase():
    mask = np.zeros((4, 6, 6), bool)
    mask[:, 1:5, 1:5] = True
    void = np.zeros_like(mask)
    void[:, 2, 2] = True
    ds = sample(void, mask)
    assert int(phase_field(ds, "matter").sum()) == mask.sum() - 4
    assert int(phase_field(ds, "void").sum()) == 4
    with pytest.raises(ValueError, match="phase"):
        phase_field(ds, "air")


@pytest.mark.parametrize("fmt", ["stl", "ply", "obj"])
def test_surface_files_read_back_with_meshio_and_trimesh(tmp_path, fmt):
    ds = sample(ball(5), step=(0.4, 0.4, 0.4))
    m = surface_mesh(ds, "void", smooth=3)
    path = write_surface(m, tmp_path / f"s.{fmt}")
    back = meshio.read(path)
    assert back.cells[0].type == "triangle" and len(back.cells[0].data) == m.n_faces
    loaded = trimesh.load(path, force="mesh")  # merges STL's repeated vertices
    assert loaded.is_watertight and loaded.is_winding_consistent
    assert loaded.volume == pytest.approx(m.volume, rel=1e-5)
    if fmt != "stl":
        np.testing.assert_allclose(back.points, m.vertices, rtol=1e-8, atol=1e-8)
    assert [p.name for p in tmp_path.iterdir()] == [f"s.{fmt}"]  # no temporary left


def test_empty_phase_is_a_clear_error():
    ds = sample(np.zeros((3, 3, 3), bool))
    with pytest.raises(ValueError, match="no grid point"):
        surface_mesh(ds, "void")


# ---------------------------------------------------------------- volume meshes


def test_voxel_mesh_cells_points_order_and_labels():
    rng = np.random.default_rng(7)
    void = rng.random((5, 6, 7)) < 0.4
    ds = sample(void)
    m = voxel_mesh(ds, "void")
    cells = m.cells[0].data
    assert m.cells[0].type == "hexahedron"
    assert len(cells) == void.sum()
    # Points: exactly the distinct corners of the void cells (slow obvious reference).
    corners = {
        (k + a, j + b, i + c)
        for k, j, i in zip(*np.nonzero(void), strict=True)
        for a, b, c in itertools.product((0, 1), repeat=3)
    }
    assert len(m.points) == len(corners)
    assert len(np.unique(m.points.round(9), axis=0)) == len(m.points)
    # VTK order: p1 - p0 = +dx, p3 - p0 = +dy, p4 - p0 = +dz, so the Jacobian is positive.
    p = m.points[cells]
    np.testing.assert_allclose(p[:, 1] - p[:, 0], np.broadcast_to([0.5, 0, 0], (len(cells), 3)))
    np.testing.assert_allclose(p[:, 3] - p[:, 0], np.broadcast_to([0, 0.5, 0], (len(cells), 3)))
    np.testing.assert_allclose(p[:, 4] - p[:, 0], np.broadcast_to([0, 0, 0.4], (len(cells), 3)))
    np.testing.assert_allclose(p[:, 6] - p[:, 0], np.broadcast_to([0.5, 0.5, 0.4], (len(cells), 3)))
    # Cell centres are the grid points of the phase, in mm.
    centre = p.mean(axis=1)
    k, j, i = np.nonzero(void)
    expected = np.column_stack([-3 + 0.5 * i, -3 + 0.5 * j, 0.4 * k])
    np.testing.assert_allclose(centre, expected, atol=1e-12)
    labels, _ = void_labels(void)
    np.testing.assert_array_equal(m.cell_data["void_label"][0], labels[k, j, i])
    assert set(m.cell_data["phase"][0]) == {2}
    matter = voxel_mesh(ds, "matter")
    assert len(matter.cells[0].data) == (~void).sum()
    assert set(matter.cell_data["phase"][0]) == {1}


@pytest.mark.parametrize(
    ("fmt", "engine", "compress"),
    [
        ("vtu", "isa_data", True),
        ("vtu", "isa_data", False),
        ("vtu", "meshio", True),
        ("msh", "", 0),
    ],
)
def test_volume_files_read_back_with_meshio(tmp_path, fmt, engine, compress):
    void = np.random.default_rng(1).random((4, 5, 6)) < 0.5
    m = voxel_mesh(sample(void), "void")
    kw = {"engine": engine, "compress": compress} if engine else {}
    path = write_volume(m, tmp_path / f"v.{fmt}", **kw)
    back = meshio.read(path)
    assert back.cells[0].type == "hexahedron"
    np.testing.assert_array_equal(back.cells[0].data, m.cells[0].data)
    np.testing.assert_allclose(back.points, m.points)
    np.testing.assert_array_equal(back.cell_data["void_label"][0], m.cell_data["void_label"][0])
    if fmt == "vtu":
        np.testing.assert_array_equal(back.cell_data["phase"][0], m.cell_data["phase"][0])


# ---------------------------------------------------------------- images


def test_vti_holds_the_field_with_spacing_and_origin(tmp_path):
    rng = np.random.default_rng(2)
    void = rng.random((4, 5, 6)) < 0.3
    mask = np.ones_like(void)
    mask[:, 0, :] = False
    ds = sample(void, mask)
    path = write_vti(ds, tmp_path / "f.vti")
    img = read_vti(path)
    assert img["spacing"] == pytest.approx((0.5, 0.5, 0.4), rel=1e-12)
    assert img["origin"] == (-3.0, -3.0, 0.0)
    expected = np.where(mask, np.where(void & mask, 2, 1), 0)
    np.testing.assert_array_equal(img["phase"], expected)
    np.testing.assert_array_equal(img["void_label"], void_labels(void & mask)[0])
    # Uncompressed variant, decoded independently: the XML header parses and the first
    # array is the x-fastest uint8 phase field.
    path = write_vti(ds, tmp_path / "raw.vti", compress=False)
    np.testing.assert_array_equal(read_vti(path)["phase"], expected)
    raw = path.read_bytes()
    head = raw[: raw.index(b"<AppendedData")].decode() + "</VTKFile>"
    piece = ET.fromstring(head).find("ImageData/Piece")
    assert piece.get("Extent") == "0 5 0 4 0 3"
    start = raw.index(b"_", raw.index(b'encoding="raw">')) + 1
    n = int(np.frombuffer(raw[start : start + 8], "<u8")[0])
    assert n == void.size
    flat = np.frombuffer(raw[start + 8 : start + 8 + n], np.uint8)
    assert flat[1] == expected[0, 0, 1] and flat[6] == expected[0, 1, 0]


# ---------------------------------------------------------------- selection


def test_crop_box_and_cylinder():
    c = np.arange(11) - 5.0
    void = np.zeros((11, 11, 11), bool)
    ds = voxel_dataset(void, np.ones_like(void), z=c + 5, y=c, x=c)
    box = crop(ds, box=(2, 4, -1, 1, 0, 5))
    np.testing.assert_array_equal(box.z.values, [2, 3, 4])
    np.testing.assert_array_equal(box.x.values, [0, 1, 2, 3, 4, 5])
    cyl = crop(ds, cylinder=(1.0, 0.0, 2.0, 0, 3))
    assert cyl.mask.shape == (4, 5, 5)
    yy, xx = np.meshgrid(cyl.y.values, cyl.x.values, indexing="ij")
    np.testing.assert_array_equal(cyl.mask.values[0], (xx - 1) ** 2 + yy**2 <= 4)
    with pytest.raises(ValueError, match="keeps no grid point"):
        crop(ds, box=(20, 30, -1, 1, -1, 1))
    with pytest.raises(ValueError, match="exactly one"):
        crop(ds)


def _slow_coarsen(void, mask, f, rule):
    shape = tuple(n // f for n in void.shape)
    cv, cm = np.zeros(shape, bool), np.zeros(shape, bool)
    for k, j, i in np.ndindex(shape):
        blk = np.s_[k * f : (k + 1) * f, j * f : (j + 1) * f, i * f : (i + 1) * f]
        m, v = mask[blk].sum(), (void[blk] & mask[blk]).sum()
        cm[k, j, i] = m >= f**3 / 2
        cv[k, j, i] = cm[k, j, i] and (v > m / 2 if rule == "majority" else v > 0)
    return cv, cm


@pytest.mark.parametrize("rule", ["majority", "any"])
@pytest.mark.parametrize("factor", [2, 3])
def test_coarsen_matches_a_slow_reference(rule, factor):
    rng = np.random.default_rng(factor)
    void = rng.random((7, 8, 9)) < 0.4
    mask = rng.random((7, 8, 9)) < 0.8
    ds = sample(void, mask)
    out = coarsen(ds, factor, rule=rule)
    cv, cm = _slow_coarsen(void, mask, factor, rule)
    np.testing.assert_array_equal(out.void.values, cv)
    np.testing.assert_array_equal(out.mask.values, cm)
    z = ds.z.values[: (7 // factor) * factor].reshape(-1, factor).mean(axis=1)
    np.testing.assert_allclose(out.z.values, z)


def test_keep_percolating_and_largest():
    void = np.zeros((6, 7, 7), bool)
    void[:, 1, 1] = True  # straight channel bottom to top
    void[:3, 4, 4] = True  # lower half of a channel...
    void[3:, 5, 5] = True  # ...continued only through an edge: not 6-connected
    void[2:4, 1:3, 5] = True  # 4-point blob
    ds = sample(void)
    perc = keep_voids(ds, "percolating")
    expected = np.zeros_like(void)
    expected[:, 1, 1] = True
    np.testing.assert_array_equal(perc.void.values, expected)
    largest = keep_voids(ds, "largest:2")
    assert largest.void.values.sum() == 6 + 4
    assert keep_voids(ds, ("largest", 1)).void.values[:, 1, 1].all()
    for bad in ("largest:0", "largest:x", "biggest", "percolating:2"):
        with pytest.raises(ValueError, match="keep"):
            keep_voids(ds, bad)


# ---------------------------------------------------------------- export and CLI


@pytest.fixture
def sample_file(tmp_path):
    c = np.arange(-6, 7) * 0.5
    yy, xx = np.meshgrid(c, c, indexing="ij")
    mask = np.broadcast_to(yy**2 + xx**2 <= 9, (10, 13, 13)).copy()
    void = np.random.default_rng(0).random(mask.shape) < 0.3
    void[:, 6, 6] = True  # a channel through the core
    ds = voxel_dataset(void & mask, mask, z=np.arange(10) * 0.4, y=c, x=c)
    return io.save(ds, tmp_path / "s.nc")


@pytest.mark.parametrize("fmt", ["stl", "ply", "obj", "vtu", "msh", "vti"])
def test_cli_writes_every_format(tmp_path, sample_file, fmt, capsys):
    out = tmp_path / f"o.{fmt}"
    code = main(["mesh", str(sample_file), "--phase", "matter", "--format", fmt, "-o", str(out)])
    assert code == 0 and out.stat().st_size > 0
    assert "wrote" in capsys.readouterr().out
    if fmt in ("stl", "ply", "obj"):
        assert trimesh.load(out, force="mesh").is_watertight
    elif fmt == "vti":
        ds = io.open_sample(sample_file)
        assert (read_vti(out)["phase"] == 1).sum() == phase_field(ds, "matter").sum()
    else:
        ds = io.open_sample(sample_file)
        assert len(meshio.read(out).cells[0].data) == phase_field(ds, "matter").sum()


def test_cli_options_crop_coarsen_keep_smooth(tmp_path, sample_file):
    out = tmp_path / "v.vtu"
    args = ["mesh", str(sample_file), "-o", str(out), "--crop", "cyl:0,0,2", "--coarsen", "1"]
    assert main([*args, "--keep", "percolating"]) == 0
    ds = keep_voids(crop(io.open_sample(sample_file), cylinder=(0, 0, 2)), "percolating")
    assert len(meshio.read(out).cells[0].data) == ds.void.values.sum() > 0
    stl = tmp_path / "v.stl"
    code = main(["mesh", str(sample_file), "-o", str(stl), "--smooth", "5", "--keep", "largest:1"])
    assert code == 0 and trimesh.load(stl, force="mesh").is_watertight
    full = len(trimesh.load(stl, force="mesh").faces)
    code = main(["mesh", str(sample_file), "-o", str(stl), "--decimate", "0.3", "--smooth", "2"])
    reduced = trimesh.load(stl, force="mesh")
    assert code == 0 and reduced.is_watertight and len(reduced.faces) < 0.6 * full
    assert main(["mesh", str(sample_file), "-o", str(tmp_path / "c.vti"), "--coarsen", "2"]) == 0
    assert read_vti(tmp_path / "c.vti")["shape"] == (5, 6, 6)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--crop", "sphere:1,2"], "--crop"),
        (["--crop", "box:1,2,3"], "6 numbers"),
        (["--crop", "box:100,200,0,1,0,1"], "keeps no grid point"),
        (["--keep", "largest:0"], "keep"),
        (["--coarsen", "0"], "--coarsen"),
        (["--coarsen", "50"], "larger than the grid"),
        (["--decimate", "1.5"], "--decimate"),
        (["--format", "vtu", "--smooth", "3"], "smoothing"),
        (["--format", "ply"], "does not end in .ply"),
    ],
)
def test_cli_bad_options_exit_2_with_one_line_and_no_file(
    tmp_path, sample_file, capsys, extra, message
):
    out = tmp_path / ("o.vtu" if "vtu" in extra else "o.stl")
    assert main(["mesh", str(sample_file), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert list(tmp_path.iterdir()) == [sample_file]


def test_cli_missing_sample_is_a_clear_error(tmp_path, capsys):
    assert main(["mesh", str(tmp_path / "none.nc"), "-o", str(tmp_path / "o.stl")]) == 2
    assert "no such sample file" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_export_mesh_refuses_unknown_format(tmp_path, sample_file):
    with pytest.raises(ValueError, match="format"):
        export_mesh(io.open_sample(sample_file), tmp_path / "o.xyz")


# ---------------------------------------------------------------- render


@pytest.mark.parametrize("phase", ["matter", "void"])
def test_render_core_writes_a_png_of_the_core(tmp_path, sample_file, phase):
    import matplotlib.image as mpimg

    path = render_core(io.open_sample(sample_file), tmp_path / "c.png", phase, width=160, inset=0)
    img = mpimg.imread(path)
    assert img.shape[1] == 160 and img.shape[2] in (3, 4)
    rgb = img[..., :3]
    white = np.all(rgb > 0.98, axis=2)
    assert 0.1 < white.mean() < 0.9  # background around a core that fills part of the view
    if phase == "void":  # blue channels are drawn
        assert np.any(rgb[..., 2] > rgb[..., 0] + 0.2)
    with pytest.raises(ValueError, match="phase"):
        render_core(io.open_sample(sample_file), tmp_path / "x.png", "air")
