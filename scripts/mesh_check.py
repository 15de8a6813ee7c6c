#!/usr/bin/env python3
"""Checks a triangle mesh (PLY or OBJ) with Open3D and trimesh, independently of lumetric.

Prints one JSON object:
  vertices, faces            counts as read (trimesh, process=False: no merging)
  pieces                     edge-connected triangle clusters (Open3D cluster_connected_triangles)
  largest_piece_fraction     faces of the largest piece / all faces
  unreferenced_vertices      vertices in no face
  boundary_edges             edges of exactly one face
  non_manifold_edges         edges of three or more faces (Open3D)
  non_manifold_vertices      vertices whose faces do not form one fan (Open3D)
  vertex_manifold, edge_manifold   Open3D's verdicts
  winding_consistent         trimesh: every shared edge is traversed in opposite directions
  facing_camera_fraction     faces whose normal points towards the origin (a camera-frame mesh)
  obj_ply_same_vertices      with --compare OTHER: the other file has the same vertex count/order

Usage: mesh_check.py MESH [--compare OTHER_MESH]
Exit status 0 when it could read the mesh, 2 otherwise.
"""

import json
import sys

import numpy as np


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    path = argv[1]
    other = argv[argv.index("--compare") + 1] if "--compare" in argv else None
    import open3d as o3d
    import trimesh

    tm = trimesh.load(path, process=False, force="mesh")
    faces = np.asarray(tm.faces, dtype=np.int64)
    verts = np.asarray(tm.vertices, dtype=np.float64)
    out = {"vertices": int(len(verts)), "faces": int(len(faces))}

    referenced = np.zeros(len(verts), dtype=bool)
    if len(faces):
        referenced[faces.ravel()] = True
    out["unreferenced_vertices"] = int((~referenced).sum())

    if len(faces):
        edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        out["boundary_edges"] = int((counts == 1).sum())
        a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
        n = np.cross(b - a, c - a)
        centroid = (a + b + c) / 3.0
        out["facing_camera_fraction"] = float((np.einsum("ij,ij->i", n, -centroid) > 0).mean())
        out["winding_consistent"] = bool(tm.is_winding_consistent)
    else:
        out["boundary_edges"] = 0
        out["facing_camera_fraction"] = 0.0
        out["winding_consistent"] = True

    om = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts), o3d.utility.Vector3iVector(faces.astype(np.int32)))
    if len(faces):
        clusters, sizes, _ = om.cluster_connected_triangles()
        sizes = np.asarray(sizes)
        out["pieces"] = int(len(sizes))
        out["largest_piece_fraction"] = float(sizes.max() / len(faces))
    else:
        out["pieces"] = 0
        out["largest_piece_fraction"] = 0.0
    out["non_manifold_edges"] = int(len(np.asarray(om.get_non_manifold_edges(allow_boundary_edges=True))))
    out["non_manifold_vertices"] = int(len(np.asarray(om.get_non_manifold_vertices())))
    out["edge_manifold"] = bool(om.is_edge_manifold(allow_boundary_edges=True))
    out["vertex_manifold"] = bool(om.is_vertex_manifold())

    if other is not None:
        to = trimesh.load(other, process=False, force="mesh")
        ov = np.asarray(to.vertices, dtype=np.float64)
        same = ov.shape == verts.shape and np.allclose(ov, verts, atol=1e-3)
        out["obj_ply_same_vertices"] = bool(same)
        out["compare_vertices"] = int(len(ov))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except (OSError, ValueError) as e:
        print(f"mesh_check: {e}", file=sys.stderr)
        sys.exit(2)
