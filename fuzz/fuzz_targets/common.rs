//! Checks shared by the mesh targets: whatever the input, a mesh that
//! parses must satisfy the invariants `TriangleMesh::new` promises.

use polylight_core::scene::geometry::TriangleMesh;

/// Largest deviation of a vertex normal's length from 1.
const UNIT_NORMAL_TOL: f64 = 1e-9;

pub fn check_mesh(m: &TriangleMesh) {
    let n = m.positions().len();
    assert_eq!(m.normals().len(), n, "one normal per vertex");
    assert!(m.positions().iter().all(|p| p.is_finite()), "finite positions");
    for nn in m.normals() {
        assert!(nn.is_finite() && (nn.length() - 1.0).abs() <= UNIT_NORMAL_TOL, "unit normal {nn:?}");
    }
    assert!(!m.triangles().is_empty(), "at least one triangle");
    for t in m.triangles() {
        assert!(t.iter().all(|&i| (i as usize) < n), "index in range {t:?} < {n}");
    }
}
