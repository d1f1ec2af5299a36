//! Convex spherical polygons (`docs/method.md` §1.3, §2.2, §3.2, §3.5).
//!
//! A spherical polygon is a list of directions whose consecutive pairs are
//! joined by great-circle arcs shorter than π. polylight's orientation is
//! **CCW-outside**: seen from outside the sphere the vertices turn
//! counter-clockwise, equivalently every edge normal `normalize(w_e × w_{e+1})`
//! points *into* the polygon, equivalently the signed solid angle is positive.
//!
//! Every plane through the origin cuts a spherical polygon along a great
//! circle, so clipping by such planes (the BSPVT's split lines, `docs/method.md` §2.2, the
//! horizon, cube-face frusta) keeps polygons spherical; the routines here work
//! on unnormalised vertices too, since a direction's length does not change
//! which side of such a plane it is on.

mod boundary;
mod plane_tree;
mod polygon;

pub use boundary::{BoundaryMerger, SNAP_PARAM, WEIGHT_TOLERANCE};
pub use plane_tree::{
    Leaf, NO_LABEL, NODE_LABEL_BASE, NodeKind, Piece, PlaneNode, PlaneTreeError, SplitRecord, TreeScratch, leaf_index,
    validate_nodes,
};

pub use polygon::{
    CONVEXITY_TOLERANCE, Labels, MAX_POLYGON_VERTICES, MERGE_ANGLE, MIN_EDGE_ANGLE, MIN_INTERIOR_MARGIN,
    MIN_SOLID_ANGLE, PolygonError, SphericalPolygon, Verts, WINDING_TOLERANCE, clean_clipped, clip_by_plane,
    signed_solid_angle, split_by_plane,
};
