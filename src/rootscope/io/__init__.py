"""Reading point clouds and RSML, writing every output file (atomically)."""

from .readers import SUPPORTED_EXTENSIONS, read_point_cloud
from .rsml import read_rsml, read_rsml_plants, write_rsml
from .writers import (
    atomic_open,
    atomic_write,
    read_skeleton_ply,
    write_point_cloud_ply,
    write_roots_csv,
    write_skeleton_ply,
    write_traits_csv,
    write_traits_json,
)

__all__ = [
    "SUPPORTED_EXTENSIONS",
    "atomic_open",
    "atomic_write",
    "read_point_cloud",
    "read_rsml",
    "read_rsml_plants",
    "read_skeleton_ply",
    "write_point_cloud_ply",
    "write_roots_csv",
    "write_rsml",
    "write_skeleton_ply",
    "write_traits_csv",
    "write_traits_json",
]
