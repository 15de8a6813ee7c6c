//! Triangulation of correspondences into 3D points.
