"""read_point_cloud: every format gives the same points; every bad input a clear RootscopeError."""

import os
import struct

import laspy
import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from rootscope.errors import RootscopeError
from rootscope.io import SUPPORTED_EXTENSIONS, read_point_cloud
from rootscope.io.readers import lzf_decompress

# --------------------------------------------------------------------------- writers for the tests


def _ply(path, pts, text=False, byte_order="<", dtype="f8", comments=(), extra=True):
    fields = [("x", dtype), ("y", dtype), ("z", dtype)]
    if extra:
        fields += [("red", "u1"), ("intensity", "f4")]
    v = np.zeros(len(pts), dtype=fields)
    v["x"], v["y"], v["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if extra:
        v["red"] = 200
        v["intensity"] = 0.5
    PlyData([PlyElement.describe(v, "vertex")], text=text, byte_order=byte_order, comments=list(comments)).write(
        str(path)
    )
    return path


def _pcd_header(n, data, fields="x y z intensity", size="4 4 4 4", typ="F F F F", count="1 1 1 1"):
    return (
        f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\n"
        f"SIZE {size}\nTYPE {typ}\nCOUNT {count}\nWIDTH {n}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode()


def _pcd_records(pts):
    rec = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4")])
    rec["x"], rec["y"], rec["z"], rec["i"] = pts[:, 0], pts[:, 1], pts[:, 2], 7.0
    return rec


def _lzf_compress(data: bytes) -> bytes:
    """A small greedy LZF encoder (literals + back-references), enough to test the decoder."""
    out, lit, i, table = bytearray(), bytearray(), 0, {}

    def flush():
        while lit:
            chunk = lit[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del lit[:32]

    while i < len(data):
        key = data[i : i + 3]
        ref = table.get(key) if len(key) == 3 else None
        table[key] = i
        if ref is not None and i - ref - 1 < 8192:
            length = 3
            while i + length < len(data) and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            off, n = i - ref - 1, length - 2
            if n < 7:
                out.append((n << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(n - 7)
            out.append(off & 0xFF)
            i += length
        else:
            lit.append(data[i])
            i += 1
    flush()
    return bytes(out)


def _las(path, pts, wkt=None):
    header = laspy.LasHeader(point_format=6 if wkt else 3, version="1.4" if wkt else "1.2")
    header.scales = np.array([2.0**-10] * 3)
    header.offsets = np.zeros(3)
    if wkt:
        header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.write(str(path))
    return path


UTM32N_WKT = (
    'PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,'
    '298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],'
    'PROJECTION["Transverse_Mercator"],PARAMETER["central_meridian",9],UNIT["metre",1],'
    'AUTHORITY["EPSG","32632"]]'
)


def _xyz_lines(pts, sep=" "):
    return "\n".join(sep.join(repr(float(v)) for v in p) for p in pts) + "\n"


# --------------------------------------------------------------------------- every format, same points


def test_ascii_ply_reads_the_points(tmp_path, cloud):
    pc = read_point_cloud(_ply(tmp_path / "a.ply", cloud, text=True))
    np.testing.assert_array_equal(pc.points, cloud)


def test_binary_little_endian_ply_reads_the_points(tmp_path, cloud):
    pc = read_point_cloud(_ply(tmp_path / "le.ply", cloud, byte_order="<"))
    np.testing.assert_array_equal(pc.points, cloud)


def test_binary_big_endian_ply_reads_the_points(tmp_path, cloud):
    pc = read_point_cloud(_ply(tmp_path / "be.ply", cloud, byte_order=">", dtype="f4"))
    np.testing.assert_array_equal(pc.points, cloud)


def test_ply_with_integer_coordinates_reads_them_as_float64(tmp_path):
    pts = np.array([[i, i * i % 7, i % 3] for i in range(20)])
    pc = read_point_cloud(_ply(tmp_path / "int.ply", pts, dtype="i2", extra=False))
    assert pc.points.dtype == np.float64
    np.testing.assert_array_equal(pc.points, pts)


def test_upper_case_extension_is_recognised(tmp_path, cloud):
    pc = read_point_cloud(_ply(tmp_path / "SCAN.PLY", cloud))
    np.testing.assert_array_equal(pc.points, cloud)


def test_ascii_pcd_reads_the_points(tmp_path, cloud):
    body = "".join(f"{x!r} {y!r} {z!r} 7\n" for x, y, z in cloud.tolist())
    p = tmp_path / "a.pcd"
    p.write_bytes(_pcd_header(len(cloud), "ascii") + body.encode())
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_binary_pcd_reads_the_points(tmp_path, cloud):
    p = tmp_path / "b.pcd"
    p.write_bytes(_pcd_header(len(cloud), "binary") + _pcd_records(cloud).tobytes())
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_binary_compressed_pcd_reads_the_points(tmp_path, cloud):
    rec = _pcd_records(cloud)
    soa = b"".join(np.ascontiguousarray(rec[f]).tobytes() for f in rec.dtype.names)
    comp = _lzf_compress(soa)
    assert len(comp) < len(soa)  # the encoder really used back-references
    p = tmp_path / "c.pcd"
    p.write_bytes(_pcd_header(len(cloud), "binary_compressed") + struct.pack("<II", len(comp), len(soa)) + comp)
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_lzf_decoder_expands_an_overlapping_back_reference():
    # literal "ab", then copy 6 bytes from 2 back: "abababab"
    assert lzf_decompress(bytes([1]) + b"ab" + bytes([(4 << 5) | 0, 1]), 8) == b"abababab"


def test_xyz_with_header_line_reads_the_points(tmp_path, cloud):
    p = tmp_path / "h.xyz"
    p.write_text("x y z\n" + _xyz_lines(cloud))
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_tab_separated_txt_without_header_reads_the_points(tmp_path, cloud):
    p = tmp_path / "t.txt"
    p.write_text(_xyz_lines(cloud, sep="\t"))
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_csv_with_comma_and_extra_columns_uses_the_named_xyz_columns(tmp_path, cloud):
    rows = "".join(f"{k}, 0.5, {x!r}, {y!r}, {z!r}, 255\n" for k, (x, y, z) in enumerate(cloud.tolist()))
    p = tmp_path / "c.csv"
    p.write_text("id,intensity,X,Y,Z,red\n" + rows)
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_csv_without_names_uses_the_first_three_numeric_columns(tmp_path, cloud):
    rows = "".join(f"pt{k},{x!r},{y!r},{z!r},9,9\n" for k, (x, y, z) in enumerate(cloud.tolist()))
    p = tmp_path / "n.csv"
    p.write_text("# exported by a scanner\n" + rows)
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_pts_with_point_count_line_and_extra_columns_reads_the_points(tmp_path, cloud):
    rows = "".join(f"{x!r} {y!r} {z!r} -1200 10 20 30\n" for x, y, z in cloud.tolist())
    p = tmp_path / "s.pts"
    p.write_text(f"{len(cloud)}\n" + rows)
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_las_reads_the_scaled_points(tmp_path, cloud):
    np.testing.assert_array_equal(read_point_cloud(_las(tmp_path / "a.las", cloud)).points, cloud)


def test_laz_reads_the_scaled_points(tmp_path, cloud):
    np.testing.assert_array_equal(read_point_cloud(_las(tmp_path / "a.laz", cloud)).points, cloud)


def test_npy_with_four_float32_columns_reads_the_first_three(tmp_path, cloud):
    p = tmp_path / "a.npy"
    np.save(p, np.column_stack([cloud, np.ones(len(cloud))]).astype(np.float32))
    pc = read_point_cloud(p)
    assert pc.points.dtype == np.float64
    np.testing.assert_array_equal(pc.points, cloud)


def test_source_is_the_path_string(tmp_path, cloud):
    p = _ply(tmp_path / "a.ply", cloud)
    assert read_point_cloud(p).source == str(p)


def test_supported_extensions_lists_every_format():
    assert set(SUPPORTED_EXTENSIONS) == {".ply", ".pcd", ".xyz", ".txt", ".csv", ".pts", ".las", ".laz", ".npy"}


# --------------------------------------------------------------------------- units


def test_ply_comment_units_mm_gives_mm(tmp_path, cloud):
    assert read_point_cloud(_ply(tmp_path / "a.ply", cloud, comments=["units mm"])).units == "mm"


def test_ply_comment_unit_colon_cm_gives_cm(tmp_path, cloud):
    assert read_point_cloud(_ply(tmp_path / "a.ply", cloud, comments=["unit: cm"])).units == "cm"


def test_units_argument_overrides_the_file(tmp_path, cloud):
    assert read_point_cloud(_ply(tmp_path / "a.ply", cloud, comments=["units mm"]), units="m").units == "m"


def test_file_without_units_gives_unknown(tmp_path, cloud):
    assert read_point_cloud(_ply(tmp_path / "a.ply", cloud)).units == "unknown"


def test_text_header_comment_units_gives_those_units(tmp_path, cloud):
    p = tmp_path / "u.xyz"
    p.write_text("# units: cm\n" + _xyz_lines(cloud))
    assert read_point_cloud(p).units == "cm"


def test_las_with_metre_crs_gives_m(tmp_path, cloud):
    assert read_point_cloud(_las(tmp_path / "m.las", cloud, wkt=UTM32N_WKT)).units == "m"


def test_las_without_crs_gives_unknown(tmp_path, cloud):
    assert read_point_cloud(_las(tmp_path / "n.las", cloud)).units == "unknown"


def test_bad_units_argument_is_rejected(tmp_path, cloud):
    with pytest.raises(RootscopeError, match="unknown units"):
        read_point_cloud(_ply(tmp_path / "a.ply", cloud), units="inch")


# --------------------------------------------------------------------------- bad inputs


def _error(path, **kw) -> str:
    with pytest.raises(RootscopeError) as info:
        read_point_cloud(path, **kw)
    msg = str(info.value)
    assert os.path.basename(str(path)) in msg
    assert "\n" not in msg
    return msg


def test_missing_path_says_does_not_exist(tmp_path):
    assert "does not exist" in _error(tmp_path / "nothere.ply")


def test_directory_says_is_a_directory(tmp_path):
    d = tmp_path / "scans.ply"
    d.mkdir()
    assert "is a directory" in _error(d)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root can read any file")
def test_unreadable_file_says_permission_denied(tmp_path, cloud):
    p = _ply(tmp_path / "locked.ply", cloud)
    p.chmod(0)
    try:
        assert "permission denied" in _error(p)
    finally:
        p.chmod(0o644)


def test_zero_byte_file_says_0_bytes(tmp_path):
    p = tmp_path / "zero.ply"
    p.write_bytes(b"")
    assert "empty (0 bytes)" in _error(p)


def test_ply_with_no_vertices_says_no_points(tmp_path):
    assert "no points" in _error(_ply(tmp_path / "none.ply", np.zeros((0, 3))))


def test_text_file_with_only_a_header_says_no_points(tmp_path):
    p = tmp_path / "hdr.xyz"
    p.write_text("x y z\n")
    assert "no points" in _error(p)


def test_binary_ply_cut_in_half_says_truncated(tmp_path, cloud):
    p = _ply(tmp_path / "cut.ply", cloud)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    assert "truncated or corrupt PLY" in _error(p)


def test_garbage_ply_says_corrupt(tmp_path):
    p = tmp_path / "junk.ply"
    p.write_bytes(b"\x00\x01 not a ply header at all\n" * 4)
    assert "corrupt PLY" in _error(p)


def test_binary_pcd_cut_short_says_truncated(tmp_path, cloud):
    p = tmp_path / "cut.pcd"
    p.write_bytes(_pcd_header(len(cloud), "binary") + _pcd_records(cloud).tobytes()[:100])
    assert "truncated PCD" in _error(p)


def test_pcd_without_data_line_says_corrupt(tmp_path):
    p = tmp_path / "nodata.pcd"
    p.write_bytes(b"VERSION 0.7\nFIELDS x y z\n")
    assert "corrupt PCD" in _error(p)


def test_two_nan_points_say_2_nan(tmp_path, cloud):
    pts = cloud.copy()
    pts[[3, 7], 1] = np.nan
    p = tmp_path / "nan.xyz"
    p.write_text(_xyz_lines(pts))
    assert "2 of 40 points have non-finite coordinates (2 NaN, 0 inf)" in _error(p)


def test_one_inf_point_says_1_inf(tmp_path, cloud):
    pts = cloud.copy()
    pts[5, 2] = np.inf
    p = tmp_path / "inf.npy"
    np.save(p, pts)
    assert "(0 NaN, 1 inf)" in _error(p)


def test_five_points_say_only_5_points(tmp_path, cloud):
    assert "only 5 points" in _error(_ply(tmp_path / "five.ply", cloud[:5]))


def test_coincident_points_say_coincident(tmp_path):
    p = tmp_path / "same.npy"
    np.save(p, np.tile([1.0, 2.0, 3.0], (20, 1)))
    assert "coincident" in _error(p)


def test_points_on_a_line_say_collinear(tmp_path):
    t = np.linspace(0.0, 1.0, 30)[:, None]
    p = tmp_path / "line.npy"
    np.save(p, np.array([1.0, 2.0, 3.0]) + t * np.array([0.3, -0.2, 0.9]))
    assert "collinear" in _error(p)


def test_thin_straight_tube_is_not_collinear(tmp_path):
    # a straight root 100 long and 0.01 thick: degenerate-looking, but a real scan
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.normal(0, 0.01, 200), rng.normal(0, 0.01, 200), np.linspace(0, -100, 200)])
    p = tmp_path / "tube.npy"
    np.save(p, pts)
    assert len(read_point_cloud(p)) == 200


def test_unknown_extension_lists_the_supported_ones(tmp_path):
    p = tmp_path / "scan.obj"
    p.write_text("v 0 0 0\n")
    msg = _error(p)
    assert "unknown file extension .obj" in msg and ".ply" in msg and ".laz" in msg


def test_corrupt_npy_says_corrupt(tmp_path):
    p = tmp_path / "bad.npy"
    p.write_bytes(b"\x93NUMPY garbage")
    assert "corrupt .npy" in _error(p)


def test_npy_with_two_columns_says_expected_shape(tmp_path):
    p = tmp_path / "two.npy"
    np.save(p, np.zeros((20, 2)))
    assert "expected (N, 3)" in _error(p)


def test_corrupt_las_says_corrupt(tmp_path):
    p = tmp_path / "bad.las"
    p.write_bytes(b"LASF" + b"\x00" * 50)
    assert "corrupt LAS" in _error(p)


def test_text_line_with_a_missing_column_names_line_3(tmp_path, cloud):
    p = tmp_path / "short.csv"
    p.write_text("x,y,z\n1,2,3\n1,2\n" + _xyz_lines(cloud, sep=","))
    assert "line 3 has no numeric x, y, z" in _error(p)


def test_header_line_with_three_numbers_is_not_taken_for_data(tmp_path, cloud):
    p = tmp_path / "dpi.txt"
    p.write_text("scan 1 of 2 at 300 dpi\n" + _xyz_lines(cloud))
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


def test_las_with_geokey_linear_unit_metre_gives_m(tmp_path, cloud):
    vlr = laspy.vlrs.known.GeoKeyDirectoryVlr()
    # GeoKey directory header (version 1.1.0, one key) + ProjLinearUnitsGeoKey = 9001 (metre)
    vlr.parse_record_data(struct.pack("<4H", 1, 1, 0, 1) + struct.pack("<4H", 3076, 0, 1, 9001))
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([2.0**-10] * 3)
    header.vlrs.append(vlr)
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud[:, 0], cloud[:, 1], cloud[:, 2]
    las.write(str(tmp_path / "g.las"))
    assert read_point_cloud(tmp_path / "g.las").units == "m"
