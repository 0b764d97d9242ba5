"""A .ply/.pcd file that cannot be read whole (cut short, or a header that
declares more points than the file holds) is refused, not read as zeros."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from egrasp_drake.apps.cli import load_cloud, main
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.point_files import check_point_file
from egrasp_drake.estimation.synthetic import ellipsoid_surface

o3d = pytest.importorskip("open3d")

#: (suffix, write_point_cloud keyword arguments)
FORMATS = {
    "binary.ply": {},
    "ascii.ply": {"write_ascii": True},
    "binary.pcd": {},
    "ascii.pcd": {"write_ascii": True},
    "compressed.pcd": {"compressed": True},
}


def cloud() -> np.ndarray:
    return ellipsoid_surface([0.04, 0.03, 0.02], 600, seed=1).points + [0.8, 0.0, 0.02]


def write(path, points, **kw):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.colors = o3d.utility.Vector3dVector(np.full_like(points, 0.5))
    assert o3d.io.write_point_cloud(str(path), pcd, **kw)
    return path


@pytest.mark.parametrize("name", FORMATS)
def test_whole_files_pass_and_declare_their_points(tmp_path, name):
    pts = cloud()
    p = write(tmp_path / name, pts, **FORMATS[name])
    assert check_point_file(p) == len(pts)
    assert load_cloud(p).shape == pts.shape


@pytest.mark.parametrize("name", FORMATS)
def test_a_file_cut_at_two_thirds_is_refused(tmp_path, name):
    p = write(tmp_path / name, cloud(), **FORMATS[name])
    data = p.read_bytes()
    p.write_bytes(data[: 2 * len(data) // 3])
    with pytest.raises(PointCloudError, match="truncated or corrupt") as e:
        load_cloud(p, "target cloud")
    assert str(p) in str(e.value)


@pytest.mark.parametrize("name", FORMATS)
def test_a_header_declaring_more_points_than_the_data_is_refused(tmp_path, name):
    pts = cloud()
    p = write(tmp_path / name, pts, **FORMATS[name])
    data = p.read_bytes()
    n = len(pts)
    lie = data.replace(f"vertex {n}\n".encode(), f"vertex {n + 100}\n".encode(), 1)
    lie = lie.replace(f"WIDTH {n}\n".encode(), f"WIDTH {n + 100}\n".encode(), 1)
    lie = lie.replace(f"POINTS {n}\n".encode(), f"POINTS {n + 100}\n".encode(), 1)
    assert lie != data
    p.write_bytes(lie)
    with pytest.raises(PointCloudError, match=f"truncated or corrupt .*{n + 100}"):
        load_cloud(p)


def test_the_command_line_says_truncated_and_exits_2(tmp_path, capsys):
    p = write(tmp_path / "t.ply", cloud())
    data = p.read_bytes()
    p.write_bytes(data[: 2 * len(data) // 3])
    assert main(["estimate", "--target", str(p)]) == 2
    err = capsys.readouterr().err
    assert "truncated or corrupt" in err and str(p) in err and "Traceback" not in err


def _ply(fmt: str, body: bytes, vertices: int, faces_first: bool) -> bytes:
    vertex = f"element vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\n"
    face = "element face 2\nproperty list uchar int vertex_indices\n"
    header = (
        f"ply\nformat {fmt} 1.0\n"
        + (face + vertex if faces_first else vertex + face)
        + "end_header\n"
    )
    return header.encode() + body


@pytest.mark.parametrize("order", ["<", ">"])
def test_variable_rows_before_the_vertices_are_walked(tmp_path, order):
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    faces = b"".join(struct.pack(order + "B3i", 3, 0, 1, 2) for _ in range(2))
    verts = struct.pack(order + "9f", *np.arange(9, dtype=float))
    p = tmp_path / "mesh.ply"
    p.write_bytes(_ply(fmt, faces + verts, 3, faces_first=True))
    assert check_point_file(p) == 3
    p.write_bytes(_ply(fmt, faces + verts[:-4], 3, faces_first=True))
    with pytest.raises(
        PointCloudError, match="declares 3 vertices, which need 62 bytes .* only 58"
    ):
        check_point_file(p)


def test_other_suffixes_and_garbage(tmp_path):
    assert check_point_file(tmp_path / "x.xyz") is None
    (tmp_path / "e.ply").write_bytes(b"")
    with pytest.raises(PointCloudError, match="empty"):
        check_point_file(tmp_path / "e.ply")
    (tmp_path / "h.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    with pytest.raises(PointCloudError, match="no complete header"):
        check_point_file(tmp_path / "h.ply")
    (tmp_path / "r.pcd").write_bytes(
        b"FIELDS x y z\nSIZE 4 4 4\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n4 5\n"
    )
    with pytest.raises(PointCloudError, match="row 2 of its 2 points has 2 values"):
        check_point_file(tmp_path / "r.pcd")
