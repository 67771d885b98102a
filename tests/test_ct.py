"""Specification of isa_data.ct: real CT stacks in, the virtual sample's schema out."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import tifffile
import xarray as xr
from damage import flip_in_compressed_chunk
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from scipy import ndimage

from isa_data import open_sample, read_ct, save
from isa_data.cli import main
from isa_data.ct import Box, Disc
from isa_data.ct.readers import natural_key
from isa_data.datasets import ketton_path as shipped_ketton_path


def _find_ketton() -> Path:
    """../shared/data/ketton/ketton.tif from the project root; a worktree may sit deeper."""
    root = Path(__file__).resolve().parents[1]
    for base in (root.parent, *root.parent.parents):
        candidate = base / "shared" / "data" / "ketton" / "ketton.tif"
        if candidate.is_file():
            return candidate
    return root.parent / "shared" / "data" / "ketton" / "ketton.tif"


KETTON = _find_ketton()
KETTON_SHA256 = "61082b5c8ce82c6254b313dee3c7f3c9d34b540981e66d3b86e39e9d365b887e"


def ketton_path() -> Path:
    if not KETTON.is_file():
        pytest.skip(f"test data missing: {KETTON} (see shared/data/README.md)")
    return KETTON


# --------------------------------------------------------------------------- fixtures


def sphere_voids(shape, n, rmin, rmax, seed):
    """Boolean field: union of n random spheres (the void), radii in voxels."""
    rng = np.random.default_rng(seed)
    void = np.zeros(shape, dtype=bool)
    zz, yy, xx = np.indices(shape, sparse=True)
    for _ in range(n):
        c = rng.uniform(0, shape)
        r = rng.uniform(rmin, rmax)
        void |= (zz - c[0]) ** 2 + (yy - c[1]) ** 2 + (xx - c[2]) ** 2 <= r * r
    return void


def greyscale(void, seed, dark=60.0, bright=180.0, blur=0.8, noise=8.0, air=None):
    """A CT-like grey image of a void field: two phases, blurred, noised, uint8."""
    rng = np.random.default_rng(seed)
    g = np.where(void, dark, bright)
    if air is not None:
        g = np.where(air, 40.0, g)
    g = ndimage.gaussian_filter(g, blur)
    g = g + rng.normal(0, noise, g.shape)
    return np.clip(np.rint(g), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def truth():
    return sphere_voids((24, 48, 56), 25, 3.0, 6.0, seed=1)


@pytest.fixture(scope="module")
def grey(truth):
    return greyscale(truth, seed=2)


def agreement(a, b):
    return float(np.mean(np.asarray(a) == np.asarray(b)))


# --------------------------------------------------------------------------- ketton


def test_ketton_keeps_its_porosity_and_provenance():
    ds = read_ct(ketton_path(), voxel_size=0.005)
    void, mask = ds["void"].values, ds["mask"].values
    assert void.shape == (256, 256, 256) and mask.all()
    assert int(void.sum()) == 2128392  # pore voxels counted independently: value 0
    assert round(float(void.sum() / mask.sum()), 4) == 0.1269
    raw = tifffile.imread(ketton_path())
    np.testing.assert_array_equal(void, raw == 0)
    a = ds.attrs
    assert a["isa_kind"] == "ct" and a["segmentation"] == "binary (detected)"
    assert a["void_value"] == 0 and a["voxel_size_origin"] == "user"
    np.testing.assert_allclose(a["voxel_size_mm"], [0.005] * 3)
    assert json.loads(a["source_sha256"]) == [KETTON_SHA256]
    assert a["roi"] == "whole" and "no air around a core" in a["roi_detection"]
    np.testing.assert_allclose(np.diff(ds.x.values), 0.005)
    assert ds.x.attrs["units"] == "mm"


def test_ketton_explicit_void_values(tmp_path):
    # The crop shipped with the package: runs wherever isa-data is installed.
    crop = shipped_ketton_path()
    detected = read_ct(crop, voxel_size=0.005, checksum=False)
    given0 = read_ct(crop, voxel_size=0.005, void_value=0, checksum=False)
    given255 = read_ct(crop, voxel_size=0.005, void_value=255, roi="whole", checksum=False)
    np.testing.assert_array_equal(given0.void.values, detected.void.values)
    np.testing.assert_array_equal(given255.void.values, ~detected.void.values)
    assert given0.attrs["segmentation"] == "binary"


def test_ketton_saves_and_reopens_losslessly(tmp_path):
    ds = read_ct(shipped_ketton_path(), voxel_size=(0.006, 0.005, 0.005))
    path = save(ds, tmp_path / "ketton.nc")
    back = open_sample(path)
    xr.testing.assert_identical(back[["void", "mask"]], ds[["void", "mask"]])
    for key, value in ds.attrs.items():
        np.testing.assert_array_equal(back.attrs[key], value, err_msg=key)
    # An isa-data file reads back through read_ct itself, unchanged.
    again = read_ct(path)
    np.testing.assert_array_equal(again.void.values, ds.void.values)
    np.testing.assert_allclose(again.attrs["voxel_size_mm"], [0.006, 0.005, 0.005])
    assert again.attrs["voxel_size_origin"] == "netcdf coordinates"


# --------------------------------------------------------------------------- voxel size


@pytest.mark.parametrize(
    ("kwargs", "expected", "origin"),
    [
        (dict(imagej=True, resolution=(1 / 2.5, 1 / 2.5),
              metadata={"spacing": 5.0, "unit": "um"}), (0.005, 0.0025, 0.0025),
         "imagej metadata"),
        (dict(imagej=True, resolution=(1 / 2.5, 1 / 4.0),
              metadata={"spacing": 3.0, "unit": "\\u00B5m"}), (0.003, 0.004, 0.0025),
         "imagej metadata"),
        (dict(imagej=True, resolution=(10.0, 10.0), metadata={"spacing": 0.2, "unit": "mm"}),
         (0.2, 0.1, 0.1), "imagej metadata"),
        (dict(resolution=(100.0, 50.0), resolutionunit="CENTIMETER"), (0.1, 0.2, 0.1),
         "tiff resolution tags"),
        (dict(resolution=(254.0, 254.0), resolutionunit="INCH"), (0.1, 0.1, 0.1),
         "tiff resolution tags"),
    ],
)
def test_voxel_size_from_tiff_tags(tmp_path, grey, truth, kwargs, expected, origin):
    path = tmp_path / "tagged.tif"
    tifffile.imwrite(path, grey, **kwargs)
    ds = read_ct(path, threshold="otsu", roi="whole")
    np.testing.assert_allclose(ds.attrs["voxel_size_mm"], expected, rtol=1e-6)
    assert ds.attrs["voxel_size_origin"] == origin
    np.testing.assert_allclose(np.diff(ds.z.values), expected[0], rtol=1e-6)
    np.testing.assert_allclose(np.diff(ds.y.values), expected[1], rtol=1e-6)
    np.testing.assert_allclose(np.diff(ds.x.values), expected[2], rtol=1e-6)
    # The user's value overrides and the file's is kept for the record.
    user = read_ct(path, voxel_size=0.05, threshold="otsu", roi="whole")
    assert user.attrs["voxel_size_origin"] == "user"
    np.testing.assert_allclose(user.attrs["voxel_size_file_mm"], expected, rtol=1e-6)


@pytest.mark.filterwarnings("ignore:the TIFF says:UserWarning")
@settings(max_examples=15, deadline=None)
@given(
    ppu=st.floats(0.5, 5000.0),
    unit=st.sampled_from([("CENTIMETER", 10.0), ("INCH", 25.4)]),
)
def test_resolution_tags_invert_to_mm(tmp_path_factory, ppu, unit):
    path = tmp_path_factory.mktemp("res") / "r.tif"
    img = np.zeros((2, 8, 8), np.uint8)
    img[:, :4] = 255
    tifffile.imwrite(path, img, resolution=(ppu, ppu), resolutionunit=unit[0])
    ds = read_ct(path, roi="whole", checksum=False)
    # tifffile stores the resolution as a rational; allow its rounding.
    np.testing.assert_allclose(ds.attrs["voxel_size_mm"][2], unit[1] / ppu, rtol=1e-5)


def test_screen_default_dpi_warns(tmp_path, grey):
    path = tmp_path / "dpi.tif"
    tifffile.imwrite(path, grey, resolution=(72, 72), resolutionunit="INCH")
    with pytest.warns(UserWarning, match="72 pixels per inch"):
        ds = read_ct(path, threshold="otsu", roi="whole")
    np.testing.assert_allclose(ds.attrs["voxel_size_mm"], 25.4 / 72)


def test_no_voxel_size_is_a_clear_error(tmp_path, grey):
    path = tmp_path / "plain.tif"
    tifffile.imwrite(path, grey)
    with pytest.raises(ValueError, match=r"pass voxel_size=\.\.\. in mm"):
        read_ct(path, threshold="otsu")


# --------------------------------------------------------------------------- formats


def test_multipage_tiff_segments_back(tmp_path, grey, truth):
    path = tmp_path / "scan.tif"
    tifffile.imwrite(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu")
    assert ds.attrs["roi"] == "whole"  # a block of material: no core to find
    assert agreement(ds.void, truth) >= 0.99
    assert ds.attrs["segmentation"] == "otsu"
    assert 60 < ds.attrs["segmentation_threshold"] < 180


def test_lazy_reading_gives_the_same_field(tmp_path, grey, truth, monkeypatch):
    from isa_data.ct import readers

    path = tmp_path / "scan.tif"
    tifffile.imwrite(path, grey)
    # Small slabs, so that the lazy path really crosses several chunks.
    monkeypatch.setattr(readers, "SLAB_BYTES", grey[0].nbytes * 5)
    eager = read_ct(path, voxel_size=0.1, threshold="otsu", lazy=False)
    lazy = read_ct(path, voxel_size=0.1, threshold="otsu", lazy=True)
    stack = readers.load_stack(path, lazy=True)
    assert stack.lazy and len(stack.data.chunks[0]) == 5
    assert lazy.attrs["lazy"] == 1 and eager.attrs["lazy"] == 0
    np.testing.assert_array_equal(lazy.void.values, eager.void.values)
    assert lazy.attrs["segmentation_threshold"] == eager.attrs["segmentation_threshold"]


@pytest.mark.parametrize("suffix", [".tif", ".png"])
def test_slice_folder_in_natural_order(tmp_path, grey, truth, suffix):
    folder = tmp_path / "slices"
    folder.mkdir()
    for k, plane in enumerate(grey):  # unpadded numbers: slice_2 must come before slice_10
        if suffix == ".png":
            Image.fromarray(plane).save(folder / f"slice_{k}{suffix}")
        else:
            tifffile.imwrite(folder / f"slice_{k}{suffix}", plane)
    ds = read_ct(folder, voxel_size=0.1, threshold="otsu", lazy=True)
    assert agreement(ds.void, truth) >= 0.99
    files = json.loads(ds.attrs["source_files"])
    assert [Path(f).name for f in files[:3]] == [f"slice_{k}{suffix}" for k in range(3)]
    assert len(json.loads(ds.attrs["source_sha256"])) == grey.shape[0]
    by_glob = read_ct(str(folder / f"slice_*{suffix}"), voxel_size=0.1, threshold="otsu")
    np.testing.assert_array_equal(by_glob.void.values, ds.void.values)
    # As a shell expands slices/*.tif: lexical order, put right by the natural sort.
    listed = sorted(str(f) for f in folder.iterdir())
    out = tmp_path / "listed.nc"
    assert main(["ct", "import", *listed, "--voxel-size", "0.1", "--threshold", "otsu",
                 "-o", str(out)]) == 0
    np.testing.assert_array_equal(open_sample(out).void.values, ds.void.values)


def test_natural_key():
    names = ["s10.tif", "s2.tif", "s1.tif", "S3.tif"]
    assert sorted(names, key=natural_key) == ["s1.tif", "s2.tif", "S3.tif", "s10.tif"]


@pytest.mark.parametrize("order", ["little", "big"])
def test_raw_volume(tmp_path, grey, truth, order):
    data = grey.astype(np.uint16) * 200  # a 16-bit scan
    path = tmp_path / "scan.raw"
    path.write_bytes(b"HEAD" + data.astype(">u2" if order == "big" else "<u2").tobytes())
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", shape=data.shape, dtype="uint16",
                 byte_order=order, offset=4)
    assert agreement(ds.void, truth) >= 0.99
    assert ds.attrs["source_format"] == "raw"


def test_npy_float_and_bright_void(tmp_path, grey, truth):
    path = tmp_path / "scan.npy"
    np.save(path, (255.0 - grey.astype(np.float32)) / 255.0)  # voids bright, floats
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", void_side="bright")
    assert agreement(ds.void, truth) >= 0.99
    assert ds.attrs["void_side"] == "bright"


@pytest.mark.parametrize("lazy", [False, True])
@pytest.mark.parametrize("kind", ["npy", "tiff", "raw", "slices"])
def test_float16_stacks_are_read_as_float32(tmp_path, grey, kind, lazy, monkeypatch):
    """float16 (half-precision) scans segment as their float32 values do, eagerly and by
    slabs sized for the widened values, and the provenance says so."""
    from isa_data.ct import readers

    # Slabs of two float32 slices: four of the file's float16 ones would be twice that.
    monkeypatch.setattr(readers, "SLAB_BYTES", 2 * grey[0].size * 4)
    half = (grey / 255.0).astype(np.float16)
    kwargs: dict = {}
    if kind == "npy":
        path = tmp_path / "scan.npy"
        np.save(path, half)
    elif kind == "tiff":
        path = tmp_path / "scan.tif"
        tifffile.imwrite(path, half)
    elif kind == "raw":
        path = tmp_path / "scan.raw"
        path.write_bytes(half.astype(">f2").tobytes())
        kwargs = dict(shape=half.shape, dtype="float16", byte_order="big")
    else:
        path = tmp_path / "slices"
        path.mkdir()
        for k, plane in enumerate(half):
            tifffile.imwrite(path / f"s{k}.tif", plane)
    stack = readers.load_stack(path, lazy=lazy, **kwargs)
    assert stack.data.dtype == np.float32 and stack.lazy == lazy
    np.testing.assert_array_equal(np.asarray(stack.data), half.astype(np.float32))
    if lazy:
        assert stack.data.chunks[0][0] == 2
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", roi="whole", lazy=lazy, **kwargs)
    want = read_ct(_npy(tmp_path, half.astype(np.float32)), voxel_size=0.1,
                   threshold="otsu", roi="whole")
    np.testing.assert_array_equal(ds.void.values, want.void.values)
    assert "float16 grey values widened to float32" in ds.attrs["import_notes"]


def _npy(folder: Path, values: np.ndarray) -> Path:
    path = folder / "reference.npy"
    np.save(path, values)
    return path


def test_plain_netcdf_variable_choice(tmp_path, grey, truth):
    path = tmp_path / "plain.nc"
    coords = {"k": ("k", np.arange(grey.shape[0]) * 20.0, {"units": "um"}),
              "j": ("j", np.arange(grey.shape[1]) * 10.0, {"units": "um"}),
              "i": ("i", np.arange(grey.shape[2]) * 10.0, {"units": "um"})}
    xr.Dataset({"grey": (("k", "j", "i"), grey), "other": (("k", "j", "i"), grey)},
               coords=coords).to_netcdf(path)
    with pytest.raises(ValueError, match="say which one"):
        read_ct(path, threshold="otsu")
    ds = read_ct(path, threshold="otsu", variable="grey")
    assert agreement(ds.void, truth) >= 0.99
    lazy = read_ct(path, threshold="otsu", variable="grey", lazy=True)
    assert lazy.attrs["lazy"] == 1
    np.testing.assert_array_equal(lazy.void.values, ds.void.values)
    np.testing.assert_allclose(ds.attrs["voxel_size_mm"], [0.02, 0.01, 0.01])


# --------------------------------------------------------------------------- segmentation


def test_given_threshold_matches_the_obvious_rule(tmp_path, grey):
    path = tmp_path / "scan.npy"
    np.save(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold=117, roi="whole")
    np.testing.assert_array_equal(ds.void.values, grey <= 117)
    bright = read_ct(path, voxel_size=0.1, threshold=117, void_side="bright", roi="whole")
    np.testing.assert_array_equal(bright.void.values, grey > 117)
    assert ds.attrs["segmentation_rule"] == "void where grey value <= 117"


def test_otsu_matches_skimage_on_the_whole_array(tmp_path, grey):
    from skimage.filters import threshold_otsu

    path = tmp_path / "scan.npy"
    np.save(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", roi="whole")
    expected = threshold_otsu(grey, nbins=256)  # exact for uint8 0..255
    np.testing.assert_array_equal(ds.void.values, grey <= expected)


@pytest.mark.parametrize(
    ("values", "message"),
    [((0, 1), "cannot tell how to segment"), ((3, 7), "cannot tell how to segment")],
)
def test_ambiguous_binary_stacks_ask_the_user(tmp_path, values, message):
    rng = np.random.default_rng(0)
    arr = np.where(rng.random((4, 16, 16)) < 0.3, *values).astype(np.uint8)
    path = tmp_path / "b.npy"
    np.save(path, arr)
    with pytest.raises(ValueError, match=message):
        read_ct(path, voxel_size=1.0)
    ds = read_ct(path, voxel_size=1.0, void_value=values[1], roi="whole")
    np.testing.assert_array_equal(ds.void.values, arr == values[1])


def test_void_value_on_grey_stack_is_refused(tmp_path, grey):
    path = tmp_path / "g.npy"
    np.save(path, grey)
    with pytest.raises(ValueError, match="more than two grey values"):
        read_ct(path, voxel_size=1.0, void_value=0)
    with pytest.raises(ValueError, match="cannot tell how to segment"):
        read_ct(path, voxel_size=1.0)


# --------------------------------------------------------------------------- ROI


@pytest.fixture(scope="module")
def core():
    """A cylinder of porous material (radius 20 voxels) with air around and above it."""
    shape = (30, 64, 70)
    void = sphere_voids(shape, 25, 3.0, 5.0, seed=5)
    _, yy, xx = np.indices(shape, sparse=True)
    inside = (yy - 30.0) ** 2 + (xx - 36.0) ** 2 <= 20.0**2
    inside = np.broadcast_to(inside, shape).copy()
    inside[-3:] = False  # three slices of air above the core's top
    grey = greyscale(void & inside, seed=6, air=~inside)
    return grey, void & inside, inside


def test_auto_roi_excludes_the_air_around_a_core(tmp_path, core):
    grey, void, inside = core
    path = tmp_path / "core.tif"
    tifffile.imwrite(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu")
    assert ds.attrs["roi"] == "auto disc"
    assert ds.attrs["roi_auto_trim_top"] == 3 and ds.attrs["roi_auto_trim_bottom"] == 0
    np.testing.assert_allclose(ds.attrs["roi_centre_mm"], [3.65, 3.05], atol=0.05)
    assert abs(ds.attrs["roi_radius_mm"] - (2.0 - 0.2)) < 0.1  # radius minus the margin
    oz, oy, ox = ds.attrs["roi_offset_voxels"]
    mask = ds.mask.values
    sl = np.s_[oz:oz + mask.shape[0], oy:oy + mask.shape[1], ox:ox + mask.shape[2]]
    assert not np.any(mask & ~inside[sl]), "air outside the core counted as sample"
    assert mask.sum() > 0.8 * inside[sl].sum()
    truth_in = void[sl][mask]
    assert agreement(ds.void.values[mask], truth_in) >= 0.99
    assert abs(ds.void.values.sum() / mask.sum() - truth_in.mean()) < 0.01
    # x, y are measured from the core's axis.
    assert abs(ds.x.values.mean()) < 0.1 and abs(ds.y.values.mean()) < 0.1
    # Whole field for contrast: the air would count as void.
    whole = read_ct(path, voxel_size=0.1, threshold="otsu", roi="whole")
    assert whole.void.values.mean() > 0.4


def test_given_disc_and_box(tmp_path, grey, truth):
    path = tmp_path / "scan.tif"
    tifffile.imwrite(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", roi=Disc((2.8, 2.4), 1.5))
    x = (np.arange(56) + 0.5) * 0.1 - 2.8
    y = (np.arange(48) + 0.5) * 0.1 - 2.4
    disc = x[None, :] ** 2 + y[:, None] ** 2 <= 1.5**2
    rows, cols = np.flatnonzero(disc.any(1)), np.flatnonzero(disc.any(0))
    expected = disc[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    np.testing.assert_array_equal(ds.mask.values[0], expected)
    assert not np.any(ds.void.values & ~ds.mask.values)
    np.testing.assert_allclose(ds.x.values, x[cols[0]:cols[-1] + 1])
    same = read_ct(path, voxel_size=0.1, threshold="otsu", roi="disc:2.8,2.4,1.5")
    np.testing.assert_array_equal(same.void.values, ds.void.values)
    box = read_ct(path, voxel_size=0.1, threshold="otsu", roi=Box((1.0, 2.0), (0.5, 3.0)))
    assert box.mask.values.all() and box.sizes["x"] == 10 and box.sizes["y"] == 25
    assert box.attrs["roi"] == "box"


def test_trim(tmp_path, grey, truth):
    path = tmp_path / "scan.tif"
    tifffile.imwrite(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu", roi="whole", trim=(3, 2))
    assert ds.sizes["z"] == grey.shape[0] - 5
    assert ds.attrs["trim_top"] == 3 and ds.attrs["trim_bottom"] == 2
    assert agreement(ds.void, truth[2:-3]) >= 0.99
    np.testing.assert_allclose(ds.z.values[0], 0.05)


# --------------------------------------------------------------------------- bad input


def bad_inputs(tmp_path: Path, grey: np.ndarray) -> dict[str, tuple[list[str], type, str]]:
    """name -> (CLI arguments, exception type, message fragment)."""
    garbage = tmp_path / "garbage.tif"
    garbage.write_bytes(b"this is not a tiff at all")
    damaged = tmp_path / "damaged.tif"
    damaged.write_bytes(b"II*\0" + b"\xff" * 50)  # a TIFF header, then no page at all
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    tifffile.imwrite(mixed / "s1.tif", grey[0])
    tifffile.imwrite(mixed / "s2.tif", grey[1, :40])
    cplx = tmp_path / "complex.npy"
    np.save(cplx, grey.astype(np.complex64))
    plain = tmp_path / "plain.tif"
    tifffile.imwrite(plain, grey)
    raw = tmp_path / "scan.raw"
    raw.write_bytes(grey.tobytes()[:-7])
    return {
        "missing": ([str(tmp_path / "nope.tif"), "--voxel-size", "0.1"], FileNotFoundError,
                    "no such"),
        "unreadable": ([str(garbage), "--voxel-size", "0.1"], ValueError, "not a readable TIFF"),
        "damaged header": ([str(damaged), "--voxel-size", "0.1"], ValueError,
                           "damaged.tif is not a readable TIFF file: its header is damaged"),
        "mixed sizes": ([str(mixed), "--voxel-size", "0.1"], ValueError, "differ in size"),
        "dtype": ([str(cplx), "--voxel-size", "0.1"], ValueError, "data type complex64"),
        "no voxel size": ([str(plain), "--threshold", "otsu"], ValueError, "voxel_size"),
        "empty mask": ([str(plain), "--voxel-size", "0.1", "--threshold", "otsu",
                        "--roi", "disc:100,100,1"], ValueError, "mask would be empty"),
        "trim all": ([str(plain), "--voxel-size", "0.1", "--threshold", "otsu",
                      "--trim", "20", "10"], ValueError, "removes all"),
        "no void": ([str(plain), "--voxel-size", "0.1", "--threshold", "-1", "--roi", "whole"],
                    ValueError, "leaves no void"),
        "raw size": ([str(raw), "--voxel-size", "0.1", "--shape", *map(str, grey.shape),
                      "--dtype", "uint8"], ValueError, "check shape, dtype and offset"),
    }


CASES = ["missing", "unreadable", "damaged header", "mixed sizes", "dtype", "no voxel size",
         "empty mask", "trim all", "no void", "raw size"]


def _api_kwargs(args: list[str]) -> tuple[str, dict]:
    """The read_ct call equivalent to the CLI arguments (for the API side of each case)."""
    from isa_data.cli import build_parser

    ns = build_parser().parse_args(["ct", "import", *args, "-o", "unused.nc"])
    vs = ns.voxel_size
    return ns.path[0], dict(
        voxel_size=None if vs is None else vs[0], threshold=ns.threshold, roi=ns.roi,
        trim=tuple(ns.trim), shape=ns.shape, dtype=ns.dtype,
    )


@pytest.mark.parametrize("case", CASES)
def test_bad_input_api(tmp_path, grey, case):
    args, exc, message = bad_inputs(tmp_path, grey)[case]
    path, kwargs = _api_kwargs(args)
    with pytest.raises(exc, match=message):
        read_ct(path, **kwargs)


@pytest.mark.parametrize("case", CASES)
def test_bad_input_cli_exit_2_and_no_output(tmp_path, grey, case, capsys):
    args, _, message = bad_inputs(tmp_path, grey)[case]
    out = tmp_path / "out" / "scan.nc"
    assert main(["ct", "import", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("isa-data ct: error:") and message in err
    assert "Traceback" not in err
    assert not out.exists()
    assert not (out.parent.exists() and any(out.parent.iterdir())), "partial output left"


@pytest.mark.parametrize(("shape", "what"), [((0, 32, 32), "no slices"),
                                           ((4, 0, 32), "slices of no pixels")])
def test_an_empty_stack_is_refused_as_empty(tmp_path, shape, what, capsys):
    """An empty array is refused for what it is, not for a trim that removes nothing."""
    path = tmp_path / "empty.npy"
    np.save(path, np.zeros(shape, np.uint8))
    text = f"{path} holds a stack of {what} (shape {' x '.join(map(str, shape))})"
    with pytest.raises(ValueError, match=re.escape(text)):
        read_ct(path, voxel_size=0.1, threshold="otsu")
    assert main(["ct", "import", str(path), "--voxel-size", "0.1", "--threshold", "otsu",
                 "-o", str(tmp_path / "out.nc")]) == 2
    err = capsys.readouterr().err
    assert text in err and "trim" not in err and not (tmp_path / "out.nc").exists()


def test_all_void_is_refused(tmp_path, grey):
    path = tmp_path / "g.npy"
    np.save(path, grey)
    with pytest.raises(ValueError, match="every sample voxel void"):
        read_ct(path, voxel_size=0.1, threshold=255, roi="whole")


def test_cli_writes_a_sample(tmp_path, grey, truth, capsys):
    src = tmp_path / "scan.tif"
    tifffile.imwrite(src, grey)
    out = tmp_path / "scan.nc"
    assert main(["ct", "import", str(src), "--voxel-size", "0.1", "--threshold", "otsu",
                 "-o", str(out)]) == 0
    assert "air voids" in capsys.readouterr().out
    ds = open_sample(out)
    assert ds.attrs["isa_kind"] == "ct"
    assert agreement(ds.void, truth) >= 0.99
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    assert json.loads(ds.attrs["source_sha256"]) == [digest]


# --------------------------------------------------------------------------- generated sample


@pytest.fixture(scope="module")
def generated():
    """A small generated ISA core (8 mm, eps 0.05 mm) and its CT-like grey image with air."""
    from isa_data import ISAParams, generate

    g = generate(ISAParams(diameter=8.0, height=2.0, eps=0.05), seed=3, threads=1)
    void, mask = g.void.values, g.mask.values
    return greyscale(void, seed=4, air=~mask), void, mask


def write_stack(kind: str, grey: np.ndarray, folder: Path) -> tuple[Path, dict]:
    """Write a grey stack as a multi-page TIFF, a PNG slice folder or raw; read_ct kwargs."""
    if kind == "tiff":
        path = folder / "scan.tif"
        tifffile.imwrite(path, grey)
        return path, {}
    if kind == "slices":
        path = folder / "slices"
        path.mkdir()
        for k, plane in enumerate(grey):
            Image.fromarray(plane).save(path / f"im{k}.png")
        return path, {}
    path = folder / "scan.raw"
    path.write_bytes(grey.tobytes())
    return path, {"shape": grey.shape, "dtype": "uint8"}


@pytest.mark.parametrize("kind", ["tiff", "slices", "raw"])
def test_generated_sample_segments_back(tmp_path, generated, kind):
    grey, void, mask = generated
    path, kwargs = write_stack(kind, grey, tmp_path)
    ds = read_ct(path, voxel_size=0.05, threshold="otsu", **kwargs)
    assert ds.attrs["roi"] == "auto disc"
    oz, oy, ox = ds.attrs["roi_offset_voxels"]
    got = ds.mask.values
    sl = np.s_[oz:oz + got.shape[0], oy:oy + got.shape[1], ox:ox + got.shape[2]]
    assert not np.any(got & ~mask[sl]), "air outside the generated core counted as sample"
    assert got.sum() > 0.9 * mask[sl].sum()
    assert agreement(ds.void.values[got], void[sl][got]) >= 0.99
    np.testing.assert_allclose(ds.attrs["roi_centre_mm"], [4.0, 4.0], atol=0.05)


def test_generated_sample_file_reads_back_unchanged(tmp_path):
    from isa_data import ISAParams, generate

    g = generate(ISAParams(diameter=6.0, height=1.0, eps=0.1), seed=2, threads=1)
    path = save(g, tmp_path / "virtual.nc")
    ds = read_ct(path)
    np.testing.assert_array_equal(ds.mask.values, g.mask.values)
    np.testing.assert_array_equal(ds.void.values, g.void.values)
    np.testing.assert_allclose(ds.x.values, g.x.values)
    assert ds.attrs["segmentation"] == "binary" and ds.attrs["void_value"] == 1


@pytest.fixture(scope="module")
def small_sample():
    from isa_data import ISAParams, generate

    return generate(ISAParams(diameter=6.0, height=1.0, eps=0.1), seed=2, threads=1)


def test_a_damaged_sample_file_is_not_imported_again(tmp_path, small_sample, capsys):
    """Values changed behind an isa-data sample's stamp (its mask, stored as one slice):
    ct import refuses it instead of writing the damage out under a fresh stamp."""
    import netCDF4

    from isa_data import SampleFileError

    path = save(small_sample, tmp_path / "virtual.nc")
    with netCDF4.Dataset(path, "a") as nc:
        mask = nc.variables["mask"]
        assert mask.dimensions == ("y", "x")
        mask[10, 10:30] = 1 - mask[10, 10:30]
    with pytest.raises(SampleFileError, match=r"'mask' differ .*checksum"):
        read_ct(path)
    out = tmp_path / "again.nc"
    assert main(["ct", "import", str(path), "--voxel-size", "0.1", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path} is damaged" in err and "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("kind", ["stamped sample", "unstamped sample", "plain"])
@pytest.mark.parametrize("lazy", [False, True])
def test_a_damaged_netcdf_chunk_is_one_line(tmp_path, small_sample, grey, kind, lazy, capsys):
    """A compressed chunk the library cannot read: one line naming the file (exit 2),
    not netCDF4's RuntimeError, for an isa-data sample (checked against its stamp, or,
    written by an older isa-data, not) and for a plain NetCDF stack, read at once or
    lazily (then when the segmentation reads the slab)."""
    import netCDF4

    path = tmp_path / "scan.nc"
    if kind == "plain":
        xr.Dataset({"grey": (("z", "y", "x"), grey)}).to_netcdf(
            path, engine="netcdf4", encoding={"grey": {
                "zlib": True, "complevel": 4, "shuffle": False, "chunksizes": grey.shape}})
        first = grey
    else:
        save(small_sample, path)
        if kind == "unstamped sample":
            with netCDF4.Dataset(path, "a") as nc:
                nc.delncattr("isa_complete")
        with netCDF4.Dataset(path) as nc:
            first = small_sample.void.values[:nc.variables["void"].chunking()[0]]
    flip_in_compressed_chunk(path, first, 8)
    options = ["--threshold", "otsu"] if kind == "plain" else []
    with pytest.raises(ValueError, match=rf"{path} is damaged: .*cannot be read"):
        read_ct(path, voxel_size=0.1, threshold="otsu" if kind == "plain" else None,
                lazy=lazy)
    out = tmp_path / "again.nc"
    assert main(["ct", "import", str(path), "--voxel-size", "0.1", *options,
                 "--lazy" if lazy else "--no-lazy", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path} is damaged" in err and "Traceback" not in err and not out.exists()
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("dtype", "high"), [(np.uint8, 255), (np.uint16, 65535)])
def test_binary_detection_and_void_side(tmp_path, truth, dtype, high):
    arr = np.where(truth, 0, high).astype(dtype)
    path = tmp_path / "b.tif"
    tifffile.imwrite(path, arr)
    dark = read_ct(path, voxel_size=0.1)
    np.testing.assert_array_equal(dark.void.values, truth)
    assert dark.attrs["segmentation"] == "binary (detected)" and dark.attrs["void_value"] == 0
    bright = read_ct(path, voxel_size=0.1, void_side="bright", roi="whole")
    np.testing.assert_array_equal(bright.void.values, ~truth)
    assert bright.attrs["void_value"] == high


@pytest.mark.parametrize("t", [-3.5, 0, 0.5, 117.2, 254.9, 255, 300])
@pytest.mark.parametrize("side", ["dark", "bright"])
def test_integer_fast_threshold_is_exact(t, side):
    from isa_data.ct.segment import Segmentation, apply_segmentation

    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (3, 8, 9), dtype=np.uint8)
    region = np.ones((8, 9), bool)
    region[0] = False
    got = apply_segmentation(a, Segmentation("threshold", side, threshold=t), region)
    expected = (a.astype(float) <= t) if side == "dark" else (a.astype(float) > t)
    np.testing.assert_array_equal(got, expected & region)


def test_basic_measures_match_the_generator_schema(tmp_path, core):
    grey, _, _ = core
    path = tmp_path / "core.tif"
    tifffile.imwrite(path, grey)
    ds = read_ct(path, voxel_size=0.1, threshold="otsu")
    void, mask = ds.void.values, ds.mask.values
    assert float(ds.air_voids) == void.sum() / mask.sum()
    np.testing.assert_allclose(ds.air_voids_profile.values,
                               void.sum(axis=(1, 2)) / mask.sum(axis=(1, 2)))
    assert ds.air_voids_profile.attrs["units"] == "1"
    back = open_sample(save(ds, tmp_path / "core.nc"))
    xr.testing.assert_identical(back[["void", "mask", "air_voids", "air_voids_profile"]],
                                ds[["void", "mask", "air_voids", "air_voids_profile"]])


def test_slice_folder_voxel_size_from_the_first_slice(tmp_path, grey):
    folder = tmp_path / "tagged"
    folder.mkdir()
    for k, plane in enumerate(grey[:6]):
        tifffile.imwrite(folder / f"z{k}.tif", plane, resolution=(50.0, 50.0),
                         resolutionunit="CENTIMETER")
    ds = read_ct(folder, threshold="otsu", roi="whole")
    np.testing.assert_allclose(ds.attrs["voxel_size_mm"], [0.2, 0.2, 0.2])
    assert ds.attrs["voxel_size_origin"] == "tiff resolution tags of the first slice"
    assert "z spacing taken equal to x" in ds.attrs["import_notes"]


def test_cli_bad_voxel_size_count(tmp_path, grey, capsys):
    src = tmp_path / "scan.tif"
    tifffile.imwrite(src, grey)
    out = tmp_path / "scan.nc"
    assert main(["ct", "import", str(src), "--voxel-size", "0.1", "0.2", "-o", str(out)]) == 2
    assert "one or three values" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(lazy="sometimes"), "lazy"),
        (dict(void_side="grey"), "void_side"),
        (dict(threshold="median"), "threshold"),
        (dict(threshold=100, void_value=0), "not both"),
        (dict(roi="circle"), "roi"),
        (dict(roi="disc:1,2"), "3 numbers"),
        (dict(trim=(-1, 0)), "negative"),
        (dict(voxel_size=-0.1), "voxel_size"),
        (dict(voxel_size=(0.1, 0.1)), "voxel_size"),
    ],
)
def test_bad_options_are_named(tmp_path, grey, kwargs, message):
    path = tmp_path / "scan.npy"
    np.save(path, grey)
    kwargs = {"voxel_size": 0.1, "threshold": "otsu", **kwargs}
    if "void_value" in kwargs and kwargs.get("threshold") == "otsu":
        del kwargs["threshold"]
    with pytest.raises(ValueError, match=message):
        read_ct(path, **kwargs)
