"""The readers (issue 30): OME-TIFFs in every DimensionOrder the schema allows read to the same
array and metadata, OME units converted by ome-types (nm -> um, ms -> s, a missing unit the OME
default), disagreements with given values refused naming the file and both values, and the vendor
path (bioio) carrying the frame interval, tested with a fake BioImage where bioio is absent."""

import datetime
import sys
import types

import numpy as np
import pytest
import tifffile

from cellwet import CellwetError
from cellwet.analysis.io import open_stack, write_ome_tiff
from cellwet.analysis.readers.ome import UNCALIBRATED_UNITS, ome_physical, parse_ome, pixels_physical
from cellwet.analysis.readers.vendor import bioio_frame_interval, open_with_bioio

SIZES = {"T": 3, "C": 2, "Z": 4, "Y": 12, "X": 10}
# the six OME DimensionOrders and the axes (slowest first) tifffile stores each as
ORDERS = {"XYZCT": "TCZYX", "XYZTC": "CTZYX", "XYCTZ": "ZTCYX", "XYCZT": "TZCYX", "XYTCZ": "ZCTYX",
          "XYTZC": "CZTYX"}
OME_NM_MS = {"PhysicalSizeX": 650.0, "PhysicalSizeXUnit": "nm", "PhysicalSizeY": 650.0,
             "PhysicalSizeYUnit": "nm", "PhysicalSizeZ": 1.5, "PhysicalSizeZUnit": "µm",
             "TimeIncrement": 1500.0, "TimeIncrementUnit": "ms"}


def reference() -> np.ndarray:
    """A T x C x Z x Y x X array whose every plane differs."""
    n = int(np.prod(list(SIZES.values())))
    return (np.arange(n, dtype=np.uint16) * 7 % 65521).reshape(tuple(SIZES.values()))


def stored(ref: np.ndarray, axes: str) -> np.ndarray:
    """``ref`` (TCZYX) transposed to ``axes``."""
    return np.ascontiguousarray(np.transpose(ref, ["TCZYX".index(a) for a in axes]))


def read_all(st) -> np.ndarray:
    return np.stack([np.stack([st.frame(t, z) for z in range(st.n_slices)]) for t in range(st.n_frames)])


@pytest.mark.parametrize("compression", [None, "zlib"])  # positioned reads, and decoded pages
@pytest.mark.parametrize("order", sorted(ORDERS))
def test_every_ome_dimension_order_reads_to_the_same_array_and_metadata(tmp_path, order, compression):
    ref = reference()
    axes = ORDERS[order]
    p = tmp_path / f"{order}.ome.tif"
    tifffile.imwrite(p, stored(ref, axes), ome=True, photometric="minisblack", compression=compression,
                     metadata={"axes": axes, **OME_NM_MS})
    with tifffile.TiffFile(p) as tf:
        assert f'DimensionOrder="{order}"' in tf.ome_metadata
    for c in range(SIZES["C"]):
        with open_stack(p, channel=c, require_time=True) as st:
            assert (st.axes, st.shape) == ("TZYX", (3, 4, 12, 10))
            assert st.pixel_size_um == pytest.approx(0.65) and st.pixel_size_source == "OME PhysicalSizeX"
            assert st.frame_interval_s == pytest.approx(1.5) and st.frame_interval_source == "OME TimeIncrement"
            assert st.z_step_um == pytest.approx(1.5) and st.n_channels == 2 and st.channel == c
            np.testing.assert_array_equal(read_all(st), ref[:, c])
            reordered = [n for n in st.notes if n.startswith("stored as")]
            assert reordered == ([] if axes.replace("C", "") == "TZYX" else
                                 [f"stored as {axes.replace('C', '')} (OME DimensionOrder {order}): read as TZYX"])


def test_tzyx_and_ztyx_files_read_alike(tmp_path):
    """The issue's case: the same T x Z movie saved with Z before T (a valid OME order) reads as
    the TZYX file does: same planes, same info apart from the note saying how it was stored."""
    ref = reference()[:, 0]
    info = {}
    for axes in ("TZYX", "ZTYX"):
        p = tmp_path / f"{axes}.ome.tif"
        data = ref if axes == "TZYX" else np.ascontiguousarray(ref.transpose(1, 0, 2, 3))
        tifffile.imwrite(p, data, ome=True, photometric="minisblack", metadata={"axes": axes, **OME_NM_MS})
        with open_stack(p, require_time=True) as st:
            np.testing.assert_array_equal(read_all(st), ref)
            info[axes] = {k: v for k, v in st.info().items() if k not in ("path", "notes")}
            info[axes]["notes"] = [n for n in st.notes if not n.startswith("stored as")]
    assert info["TZYX"] == info["ZTYX"]
    assert info["TZYX"]["pixel_size_um"] == pytest.approx(0.65)
    assert info["TZYX"]["frame_interval_s"] == pytest.approx(1.5)


def test_a_shaped_tiff_naming_z_before_t_is_read_as_tzyx(tmp_path):
    ref = reference()[:, 0]
    p = tmp_path / "shaped.tif"
    tifffile.imwrite(p, np.ascontiguousarray(ref.transpose(1, 0, 2, 3)), photometric="minisblack",
                     metadata={"axes": "ZTYX"})
    with open_stack(p, pixel_size_um=0.5) as st:
        assert st.axes == "TZYX" and st.notes == ["stored as ZTYX: read as TZYX"]
        np.testing.assert_array_equal(read_all(st), ref)


@pytest.mark.parametrize("what, given, word", [
    ("pixel_size_um", 0.5, r"pixel size \(um\) is 0\.65 in the file metadata but 0\.5 was given"),
    ("frame_interval_s", 2.0, r"frame interval \(s\) is 1\.5 in the file metadata but 2 was given")])
def test_a_given_value_that_disagrees_with_the_ome_metadata_is_refused(tmp_path, what, given, word):
    p = tmp_path / "zt.ome.tif"
    data = np.ascontiguousarray(reference()[:, 0].transpose(1, 0, 2, 3))
    tifffile.imwrite(p, data, ome=True, photometric="minisblack", metadata={"axes": "ZTYX", **OME_NM_MS})
    with pytest.raises(CellwetError, match=rf"zt\.ome\.tif \(OME (PhysicalSizeX|TimeIncrement)\): {word}"):
        open_stack(p, **{what: given})
    agree = {"pixel_size_um": 0.652, "frame_interval_s": 1.505}[what]  # within 1%: taken, source kept
    with open_stack(p, **{what: agree}) as st:
        src = st.pixel_size_source if what == "pixel_size_um" else st.frame_interval_source
        assert src.startswith("--") and "agrees with OME" in src


def test_a_missing_unit_is_the_ome_default(tmp_path):
    p = tmp_path / "nounit.ome.tif"
    tifffile.imwrite(p, np.zeros((3, 8, 8), np.uint8), ome=True, photometric="minisblack",
                     metadata={"axes": "TYX", "PhysicalSizeX": 0.4, "PhysicalSizeY": 0.4, "TimeIncrement": 20})
    with tifffile.TiffFile(p) as tf:
        xml = tf.ome_metadata
    assert "PhysicalSizeXUnit" not in xml and "TimeIncrementUnit" not in xml
    with open_stack(p, require_time=True) as st:
        assert st.pixel_size_um == pytest.approx(0.4) and st.frame_interval_s == pytest.approx(20.0)


def _xml(pixels_attrs: str, planes: str = "") -> str:
    return ('<OME xmlns="http://www.openmicroscopy.org/Schemas/OME/2016-06"><Image ID="Image:0">'
            f'<Pixels ID="Pixels:0" DimensionOrder="XYCZT" Type="uint8" SizeX="4" SizeY="4" SizeZ="1" '
            f'SizeC="1" SizeT="3" {pixels_attrs}><Channel ID="Channel:0:0" SamplesPerPixel="1"/>'
            f'<TiffData/>{planes}</Pixels></Image></OME>')


@pytest.mark.parametrize("attrs, expect", [
    ('PhysicalSizeX="2" PhysicalSizeXUnit="mm" TimeIncrement="0.5" TimeIncrementUnit="min"',
     dict(pixel_size_um=2000.0, frame_interval_s=30.0)),
    ('PhysicalSizeX="5000" PhysicalSizeXUnit="Å" TimeIncrement="1" TimeIncrementUnit="h"',
     dict(pixel_size_um=0.5, frame_interval_s=3600.0)),
    ('PhysicalSizeX="0.3" PhysicalSizeXUnit="pixel" TimeIncrement="250" TimeIncrementUnit="µs"',
     dict(frame_interval_s=2.5e-4)),
])
def test_ome_units_are_converted_by_the_library(attrs, expect):
    m = ome_physical(_xml(attrs), source="f.ome.tif")
    assert {k: m[k] for k in expect} == pytest.approx(expect)
    assert ("pixel_size_um" in m) == ("pixel_size_um" in expect)  # pixel: uncalibrated, no value


def test_every_ome_length_and_time_unit_converts_or_is_uncalibrated():
    from ome_types.model import Pixels, UnitsLength, UnitsTime

    for unit in UnitsLength:
        pix = Pixels(dimension_order="XYZCT", type="uint8", size_x=1, size_y=1, size_z=1, size_c=1, size_t=1,
                     physical_size_x=1.0, physical_size_x_unit=unit)
        m = pixels_physical(pix, source="f")
        assert ("pixel_size_um" in m) == (unit.value not in UNCALIBRATED_UNITS), unit
    for unit in UnitsTime:
        pix = Pixels(dimension_order="XYZCT", type="uint8", size_x=1, size_y=1, size_z=1, size_c=1, size_t=1,
                     time_increment=1.0, time_increment_unit=unit)
        assert pixels_physical(pix, source="f")["frame_interval_s"] > 0, unit


def test_per_plane_delta_t_in_its_unit_and_malformed_xml():
    planes = "".join(f'<Plane TheZ="0" TheC="0" TheT="{t}" DeltaT="{t * 500}" DeltaTUnit="ms"/>' for t in range(3))
    m = ome_physical(_xml('PhysicalSizeX="1"', planes), source="f")
    assert m["frame_interval_s"] == pytest.approx(0.5) and m["frame_interval_source"] == "OME Plane DeltaT"
    assert "malformed" in ome_physical("<OME><Image></OME>", source="f")["problem"]
    assert isinstance(parse_ome("not xml"), str)


def test_cellwets_own_ome_tiffs_read_as_before(tmp_path):
    data = reference()[:, 0]
    p = tmp_path / "own.ome.tif"
    write_ome_tiff(p, data, axes="TZYX", pixel_size_um=0.8, frame_interval_s=15.0, z_step_um=2.0)
    with open_stack(p, require_time=True) as st:
        assert st.info()["notes"] == [] and (st.pixel_size_um, st.frame_interval_s, st.z_step_um) == (0.8, 15.0, 2.0)
        np.testing.assert_array_equal(read_all(st), data)


# ------------------------------------------------------------------------------- bioio (vendor)
class FakeBioImage:
    """What cellwet uses of a ``bioio.BioImage``: scenes, dims, shape, sizes, planes, intervals."""

    instances: list = []
    interval = None  # what the next instance's time_interval is
    scale_t = None
    ome = None

    def __init__(self, path):
        self.path = path
        self.data = stored(reference(), "TCZYX")  # T C Z Y X
        self.scenes = ("Image:0",)
        self.current_scene_index = 0
        self.dims = types.SimpleNamespace(order="TCZYX")
        self.shape = self.data.shape
        self.dtype = self.data.dtype
        self.physical_pixel_sizes = types.SimpleNamespace(Z=1.5, Y=0.65, X=0.65)
        self.time_interval = FakeBioImage.interval
        self.scale = types.SimpleNamespace(T=FakeBioImage.scale_t, C=None, Z=1.5, Y=0.65, X=0.65)
        self.ome_metadata = FakeBioImage.ome
        self.reader = types.SimpleNamespace(time_interval=None)
        FakeBioImage.instances.append(self)

    def set_scene(self, scene):
        assert scene in self.scenes

    def get_image_data(self, order, *, T, C, Z):
        assert order == "YX"
        return self.data[T, C, Z]


@pytest.fixture
def fake_bioio(monkeypatch):
    """A ``bioio`` module whose BioImage is :class:`FakeBioImage` (whether or not bioio is installed)."""
    mod = types.ModuleType("bioio")
    mod.BioImage = FakeBioImage
    monkeypatch.setitem(sys.modules, "bioio", mod)
    for k in ("interval", "scale_t", "ome"):
        monkeypatch.setattr(FakeBioImage, k, None)
    return FakeBioImage


def test_vendor_path_imports_and_refuses_in_one_line_without_bioio(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "bioio", None)  # as if not installed
    p = tmp_path / "scan.nd2"
    p.write_bytes(b"\0" * 64)
    with pytest.raises(CellwetError, match=r"scan\.nd2: Nikon ND2 files need the optional extra 'vendor'"):
        open_stack(p)


@pytest.mark.parametrize("how, expect_source", [
    ("timedelta", "bioio time_interval"), ("scale", "bioio scale.T"), ("ome", "bioio OME TimeIncrement")])
def test_bioio_frame_interval_is_carried_through(tmp_path, fake_bioio, how, expect_source):
    if how == "timedelta":
        fake_bioio.interval = datetime.timedelta(milliseconds=1500)
    elif how == "scale":
        fake_bioio.scale_t = 1.5
    else:
        fake_bioio.ome = parse_ome(_xml('PhysicalSizeX="0.65" TimeIncrement="1500" TimeIncrementUnit="ms"'))
    p = tmp_path / "scan.czi"
    p.write_bytes(b"ZISRAWFILE")
    with open_stack(p, channel=1, require_time=True) as st:
        assert (st.axes, st.shape, st.channel, st.n_channels) == ("TZYX", (3, 4, 12, 10), 1, 2)
        assert st.frame_interval_s == pytest.approx(1.5) and st.frame_interval_source == expect_source
        assert st.pixel_size_um == pytest.approx(0.65) and st.pixel_size_source == "bioio physical_pixel_sizes"
        np.testing.assert_array_equal(read_all(st), reference()[:, 1])
    with pytest.raises(CellwetError, match=rf"scan\.czi \({expect_source}\): frame interval \(s\) is 1\.5 "
                                           r"in the file metadata but 3 was given"):
        open_stack(p, channel=1, frame_interval_s=3.0)


def test_bioio_without_an_interval_needs_one_and_a_bare_number_is_not_trusted(tmp_path, fake_bioio):
    fake_bioio.interval = types.SimpleNamespace(T=1.5)  # an older TimeInterval tuple: no unit
    p = tmp_path / "scan.lif"
    p.write_bytes(b"\0")
    with pytest.raises(CellwetError, match=r"scan\.lif: no frame interval in the file metadata; pass "
                                           r"--frame-interval-s"):
        open_stack(p, channel=0, require_time=True)
    with open_stack(p, channel=0, require_time=True, frame_interval_s=1.5) as st:
        assert st.frame_interval_source == "--frame-interval-s"
    assert bioio_frame_interval(fake_bioio("x"), source="x") == (None, None)


def test_bioio_reader_errors_are_one_line_naming_the_file(tmp_path, fake_bioio, monkeypatch):
    p = tmp_path / "scan.czi"
    p.write_bytes(b"\0")

    def broken(self, order, **kw):
        raise OSError("block 7 unreadable\nsecond line")

    monkeypatch.setattr(fake_bioio, "get_image_data", broken)
    st = open_with_bioio(p, channel=0)
    with pytest.raises(CellwetError, match=r"scan\.czi, frame 2: bioio cannot read the plane "
                                           r"\(OSError: block 7 unreadable\)$"):
        st.frame(2)


def test_io_keeps_every_name_other_modules_import():
    import cellwet.analysis.io as io

    for name in ("PLAIN_4D_NOTE", "Stack", "check_finite_plane", "check_label_dtype", "check_label_file",
                 "check_label_ids", "check_positive_option", "open_stack", "reconcile", "write_ome_tiff",
                 "frame_files", "open_with_bioio", "_settle_physical", "lossy_format", "VENDOR_SUFFIXES",
                 "LOSSY_COMPRESSIONS"):
        assert hasattr(io, name), name


def test_an_unknown_ome_unit_is_invalid_ome_and_the_missing_value_refused(tmp_path):
    p = tmp_path / "furlong.ome.tif"
    tifffile.imwrite(p, np.zeros((3, 8, 8), np.uint8), ome=True, photometric="minisblack",
                     metadata={"axes": "TYX", "PhysicalSizeX": 1.0, "PhysicalSizeXUnit": "furlong"})
    with pytest.raises(CellwetError, match=r"furlong\.ome\.tif: no pixel size in the file metadata \(its "
                                           r"OME-XML metadata is malformed \(.*\)\); pass --pixel-size-um"):
        open_stack(p)
