//! A pinhole camera set up by look-at.
//!
//! Pixel `(x, y)` (row 0 at the top) maps to the image-plane point
//! `((2(x+½)/W − 1)·a·tan(fov_y/2), (1 − 2(y+½)/H)·tan(fov_y/2))` at unit
//! distance along the view direction, `a = W/H`. Primary rays go through pixel
//! centres only: the per-pixel reference and the per-vertex image formation
//! then see exactly the same surface point per pixel.

use glam::DVec3;

/// Why camera parameters are invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// Non-finite input.
    #[error("camera parameters must be finite")]
    NonFinite,
    /// `eye == target`.
    #[error("eye and target coincide")]
    EyeAtTarget,
    /// `up` parallel to the view direction, or zero.
    #[error("the up vector is zero or parallel to the viewing direction")]
    BadUp,
    /// FOV outside (0°, 180°).
    #[error("fov_y must be in (0, 180) degrees, got {0}")]
    BadFov(f64),
    /// Zero width or height.
    #[error("image size must be at least 1 × 1 (and at most 65536 on a side), got {0} × {1}")]
    BadSize(usize, usize),
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    tan_half_fov: f64,
    width: usize,
    height: usize,
}

impl Camera {
    /// A camera at `eye` looking at `target`, `up` roughly upwards,
    /// vertical field of view `fov_y_deg` degrees, `width × height` pixels.
    ///
    /// # Errors
    /// Any [`CameraError`].
    pub fn look_at(
        eye: DVec3,
        target: DVec3,
        up: DVec3,
        fov_y_deg: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, CameraError> {
        if !(eye.is_finite() && target.is_finite() && up.is_finite() && fov_y_deg.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        let forward = (target - eye).try_normalize().ok_or(CameraError::EyeAtTarget)?;
        let right = forward.cross(up).try_normalize().ok_or(CameraError::BadUp)?;
        if forward.cross(up).length() < 1e-9 * up.length() {
            return Err(CameraError::BadUp);
        }
        if !(fov_y_deg > 0.0 && fov_y_deg < 180.0) {
            return Err(CameraError::BadFov(fov_y_deg));
        }
        if width == 0 || height == 0 || width > 65536 || height > 65536 {
            return Err(CameraError::BadSize(width, height));
        }
        Ok(Self {
            eye,
            forward,
            right,
            up: right.cross(forward),
            tan_half_fov: (fov_y_deg.to_radians() * 0.5).tan(),
            width,
            height,
        })
    }

    /// Image width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The eye position.
    #[must_use]
    pub fn eye(&self) -> DVec3 {
        self.eye
    }

    /// Unit viewing direction.
    #[must_use]
    pub fn forward(&self) -> DVec3 {
        self.forward
    }

    /// The unit direction of the primary ray through the continuous image
    /// position `(x, y)` in pixels (`(x+0.5, y+0.5)` is the centre of pixel
    /// `(x, y)`).
    #[must_use]
    pub fn direction(&self, x: f64, y: f64) -> DVec3 {
        let aspect = self.width as f64 / self.height as f64;
        let sx = (2.0 * x / self.width as f64 - 1.0) * aspect * self.tan_half_fov;
        let sy = (1.0 - 2.0 * y / self.height as f64) * self.tan_half_fov;
        (self.forward + self.right * sx + self.up * sy).normalize()
    }

    /// The primary ray direction through the centre of pixel `(px, py)`.
    #[must_use]
    pub fn pixel_direction(&self, px: usize, py: usize) -> DVec3 {
        self.direction(px as f64 + 0.5, py as f64 + 0.5)
    }

    /// Projects a world point to continuous pixel coordinates, `None` if it
    /// is behind the camera (inverse of [`Self::direction`]).
    #[must_use]
    pub fn project(&self, p: DVec3) -> Option<[f64; 2]> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let aspect = self.width as f64 / self.height as f64;
        let sx = d.dot(self.right) / z / (aspect * self.tan_half_fov);
        let sy = d.dot(self.up) / z / self.tan_half_fov;
        Some([(sx + 1.0) * 0.5 * self.width as f64, (1.0 - sy) * 0.5 * self.height as f64])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_direction() {
        let c = Camera::look_at(DVec3::new(0.3, 1.0, 2.0), DVec3::new(0.0, 0.1, 0.0), DVec3::Y, 45.0, 64, 36).unwrap();
        for &(x, y) in &[(0.5, 0.5), (10.2, 30.9), (63.5, 17.0)] {
            let p = c.eye() + c.direction(x, y) * 3.7;
            let [u, v] = c.project(p).unwrap();
            assert!((u - x).abs() < 1e-9 && (v - y).abs() < 1e-9, "{u},{v} vs {x},{y}");
        }
        // Centre of the image looks at the target; top rows look up.
        assert!((c.direction(32.0, 18.0) - c.forward()).length() < 1e-12);
        assert!(c.pixel_direction(32, 0).dot(DVec3::Y) > c.forward().dot(DVec3::Y));
        // The vertical half-angle is fov/2.
        let top = c.direction(32.0, 0.0);
        assert!((top.dot(c.forward()).acos().to_degrees() - 22.5).abs() < 1e-9);
    }

    #[test]
    fn bad_cameras_are_rejected() {
        let e = DVec3::Z;
        assert_eq!(Camera::look_at(e, e, DVec3::Y, 45.0, 4, 4), Err(CameraError::EyeAtTarget));
        assert_eq!(Camera::look_at(e, DVec3::ZERO, DVec3::Z, 45.0, 4, 4), Err(CameraError::BadUp));
        assert_eq!(Camera::look_at(e, DVec3::ZERO, DVec3::Y, 180.0, 4, 4), Err(CameraError::BadFov(180.0)));
        assert_eq!(Camera::look_at(e, DVec3::ZERO, DVec3::Y, 45.0, 0, 4), Err(CameraError::BadSize(0, 4)));
    }
}
