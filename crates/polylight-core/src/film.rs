//! Images (linear RGB with a coverage mask) and, later, per-vertex image
//! formation shared by all per-vertex methods.

/// A linear-RGB image with a per-pixel coverage flag (a primary ray hit
/// geometry). Comparisons are taken over covered pixels only; uncovered
/// pixels are black background. Row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` linear RGB values.
    pub pixels: Vec<[f32; 3]>,
    /// `width · height` coverage flags.
    pub coverage: Vec<bool>,
}

impl Image {
    /// A black, uncovered image.
    #[must_use]
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, pixels: vec![[0.0; 3]; width * height], coverage: vec![false; width * height] }
    }

    /// Flat index of pixel `(x, y)`.
    #[inline]
    #[must_use]
    pub fn index(&self, x: usize, y: usize) -> usize {
        y * self.width + x
    }
}
