//! Per-vertex visibility: cube maps, BSPVTs (paper §3.2), SH visibility for the Wang et al. baseline.
