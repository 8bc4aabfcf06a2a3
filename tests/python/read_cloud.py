"""Reads a PLY or PCD point cloud with Open3D and prints what it found as one JSON line:
point count, bounding box, whether colours came through, and the first point."""
import json
import sys

import numpy as np
import open3d as o3d

cloud = o3d.io.read_point_cloud(sys.argv[1])
points = np.asarray(cloud.points)
print(json.dumps({
    "count": int(points.shape[0]),
    "min": points.min(axis=0).tolist() if len(points) else None,
    "max": points.max(axis=0).tolist() if len(points) else None,
    "has_colors": bool(cloud.has_colors()),
    "first": points[0].tolist() if len(points) else None,
}))
