//! What a frame is rendered with, as one value ([`RenderSettings`]), and
//! the typed change of a live renderer's state ([`Change`]) with what it
//! invalidated ([`Invalidated`]).
//!
//! Every shell builds these from its own input (arguments, keywords, a
//! viewer message) and validates them here, once.

use polylight_core::methods::ShMethod;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::{FilmError, FilmSettings};
use polylight_core::render::reference::{ReferenceSettings, strata};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_io::scene_desc::MaterialDesc;
use polylight_math::sh::MAX_ORDER;
use std::collections::BTreeMap;

/// A rendering method: the Monte Carlo reference, a per-point SH method, or
/// an SH light step times stochastic shadows (`polylight_core::render::ratio`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum Method {
    /// The Monte Carlo ground truth (`polylight_core::render::reference`).
    Reference,
    /// A per-point SH method (paper eq. 5 and its baselines).
    Sh(ShMethod),
    /// The unshadowed light step times a per-evaluation shadow ratio of
    /// `shadow_rays` rays (Heitz, Hill & McGuire 2018): no precomputation.
    Ratio,
    /// The BSPVT where a triangle's corners agree about the visible light;
    /// where they do not, corrected by shadow rays with the trees as control
    /// variate (ours).
    Hybrid,
}

impl Method {
    /// Every method, the reference first.
    pub const ALL: [Self; 6] = [
        Self::Reference,
        Self::Sh(ShMethod::Bspvt),
        Self::Sh(ShMethod::Wang),
        Self::Sh(ShMethod::Unshadowed),
        Self::Ratio,
        Self::Hybrid,
    ];

    /// The name the CLI, Python and the viewer use.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Sh(m) => m.name(),
            Self::Ratio => "ratio",
            Self::Hybrid => "hybrid",
        }
    }

    /// Every name, in [`Self::ALL`]'s order.
    #[must_use]
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(Self::name).collect()
    }

    /// The SH method, if this is one.
    #[must_use]
    pub fn sh(&self) -> Option<ShMethod> {
        match self {
            Self::Sh(m) => Some(*m),
            Self::Reference | Self::Ratio | Self::Hybrid => None,
        }
    }

    /// The light step a frame of this method runs (the hybrid runs the
    /// unshadowed one too); `None` for the reference.
    #[must_use]
    pub fn light_method(&self) -> Option<ShMethod> {
        match self {
            Self::Reference => None,
            Self::Sh(m) => Some(*m),
            Self::Ratio => Some(ShMethod::Unshadowed),
            Self::Hybrid => Some(ShMethod::Bspvt),
        }
    }

    /// Whether frames of this method need precomputed visibility.
    #[must_use]
    pub fn needs_visibility(&self) -> bool {
        matches!(self, Self::Sh(ShMethod::Bspvt | ShMethod::Wang) | Self::Hybrid)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown method name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method `{0}` (expected {names})", names = Method::names().join(", "))]
pub struct UnknownRenderMethod(pub String);

impl std::str::FromStr for Method {
    type Err = UnknownRenderMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownRenderMethod(s.to_string()))
    }
}

impl From<Method> for String {
    fn from(m: Method) -> Self {
        m.name().to_string()
    }
}

impl TryFrom<String> for Method {
    type Error = UnknownRenderMethod;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<ShMethod> for Method {
    fn from(m: ShMethod) -> Self {
        Self::Sh(m)
    }
}

/// Everything a frame is rendered with, besides the scene itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// The method.
    pub method: Method,
    /// SH order n (bands `0 … n−1`) of the SH methods.
    pub order: usize,
    /// Where the SH methods evaluate the BRDF side (`ARCHITECTURE.md` §
    /// Per-pixel shading).
    pub shading: ShadingMode,
    /// Pixel filter and samples of the SH methods' image formation (the
    /// reference places each of its samples at its own sub-pixel position
    /// and uses only the filter).
    pub film: FilmSettings,
    /// Samples, seed and shadow-ray definition of the reference.
    pub reference: ReferenceSettings,
    /// Reference only: shade the shading points and interpolate, as the
    /// per-point methods form their images.
    pub per_vertex: bool,
    /// SH methods: window the view bins of the BRDF tables whose order-n
    /// reconstruction of `f_r cos θi` rings negative, as weakly as makes it
    /// non-negative (`polylight_core::brdf::window`; ours). Without it a
    /// sharp lobe at low order clamps to dark, tinted contours; with it a
    /// glossy lobe is blurred (on a gold dragon at 1280×720 it raised the
    /// error from 0.92 to 11.1 % at n = 8), so it is off by default, an
    /// opt-in for diffuse-dominated materials at n = 4.
    pub brdf_window: bool,
    /// Ratio and hybrid: shadow rays per light and evaluation (the seed and
    /// the ray's end are the reference's).
    pub shadow_rays: u32,
}

/// Shadow rays per light and evaluation of [`Method::Ratio`] and
/// [`Method::Hybrid`] by default.
pub const DEFAULT_SHADOW_RAYS: u32 = 4;

impl Default for RenderSettings {
    /// The proposed method at n = 4, vertex shading (the paper), the default
    /// film and reference.
    fn default() -> Self {
        Self {
            method: Method::Sh(ShMethod::Bspvt),
            order: 4,
            shading: ShadingMode::Vertex,
            film: FilmSettings::default(),
            reference: ReferenceSettings::default(),
            per_vertex: false,
            brdf_window: false,
            shadow_rays: DEFAULT_SHADOW_RAYS,
        }
    }
}

/// Which shading points a vertex-shaded frame shades.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum PointSet {
    /// The points of the triangles the camera's primary rays hit: all the
    /// image the engine forms needs (the CLI, Python, the lab).
    #[default]
    Seen,
    /// Every point of every triangle that may meet the camera's view
    /// frustum ([`polylight_core::render::frustum_points`]), found without
    /// primary rays: for a shell that forms the image itself from the
    /// per-point radiance (the viewer rasterises the mesh), where any such
    /// point may show, occluded or not. A camera change then costs the
    /// frustum test and the view step, plus the light step of points not
    /// yet in the light cache. Pixel and sample shading trace primary rays
    /// whatever this says.
    Frustum,
}

/// Edge samples of a whole render (`polylight render`, Python's
/// `Scene.render`): a pixel at a silhouette, crease or material boundary is
/// sampled with 64 (`FilmSettings::edge_samples`), so its coverage is
/// resolved to 1/64 where the 4 samples of the others would leave it to
/// 1/4. Interactive frames keep `FilmSettings::default()`'s none.
pub const RENDER_EDGE_SAMPLES: u32 = 64;

/// Settings that cannot be rendered, naming the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SettingsError {
    /// An SH order outside `1 ..= MAX_ORDER`.
    #[error("order must be between 1 and {MAX_ORDER}, got {0}")]
    Order(usize),
    /// Pixel samples that are not a valid perfect square.
    #[error("{0}")]
    PixelSamples(String),
    /// Edge samples that are neither 0 nor a valid perfect square.
    #[error("{0}")]
    EdgeSamples(String),
    /// Reference samples that are not a positive perfect square.
    #[error("{0}")]
    Spp(String),
    /// No shadow rays for a method that casts them.
    #[error("shadow rays must be at least 1 for method `{0}`")]
    ShadowRays(Method),
}

/// `Ok` for an SH order of `1 ..= MAX_ORDER`.
///
/// # Errors
/// [`SettingsError::Order`].
pub fn validate_order(order: usize) -> Result<(), SettingsError> {
    if (1..=MAX_ORDER).contains(&order) { Ok(()) } else { Err(SettingsError::Order(order)) }
}

impl RenderSettings {
    /// These settings with the setting fields of `change` that are given
    /// (its lights, camera and materials are not settings).
    #[must_use]
    pub fn changed_by(&self, change: &Change) -> Self {
        Self {
            method: change.method.unwrap_or(self.method),
            order: change.order.unwrap_or(self.order),
            shading: change.shading.unwrap_or(self.shading),
            film: change.film.unwrap_or(self.film),
            reference: change.reference.unwrap_or(self.reference),
            per_vertex: change.per_vertex.unwrap_or(self.per_vertex),
            brdf_window: change.brdf_window.unwrap_or(self.brdf_window),
            shadow_rays: change.shadow_rays.unwrap_or(self.shadow_rays),
        }
    }

    /// Checks every field (the order only for SH methods, the reference's
    /// samples only for the reference).
    ///
    /// # Errors
    /// The first invalid field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.film.strata().map_err(|e| match e {
            FilmError::Samples(_) => SettingsError::PixelSamples(e.to_string()),
            FilmError::EdgeSamples(_) => SettingsError::EdgeSamples(e.to_string()),
        })?;
        match self.method {
            Method::Reference => strata(self.reference.spp).map(|_| ()).map_err(|e| SettingsError::Spp(e.to_string())),
            Method::Sh(_) => validate_order(self.order),
            Method::Ratio | Method::Hybrid if self.shadow_rays == 0 => Err(SettingsError::ShadowRays(self.method)),
            Method::Ratio | Method::Hybrid => validate_order(self.order),
        }
    }
}

/// A change of a live renderer's state: every field that is `Some` (or
/// non-empty) replaces the current value. Two changes merge with the later
/// one winning field by field ([`Change::merge`]), which is how the viewer
/// coalesces the updates that arrive while a frame renders.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Change {
    /// New lights (all of them: the list replaces the scene's).
    pub lights: Option<Vec<PolygonLight>>,
    /// A new camera.
    pub camera: Option<Camera>,
    /// A new method.
    pub method: Option<Method>,
    /// A new SH order.
    pub order: Option<usize>,
    /// A new shading mode.
    pub shading: Option<ShadingMode>,
    /// New film settings.
    pub film: Option<FilmSettings>,
    /// New reference settings.
    pub reference: Option<ReferenceSettings>,
    /// Whether the reference is per vertex.
    pub per_vertex: Option<bool>,
    /// Whether the BRDF tables are windowed to a non-negative reconstruction.
    pub brdf_window: Option<bool>,
    /// Shadow rays of the ratio and the hybrid.
    pub shadow_rays: Option<u32>,
    /// Materials replaced by name.
    pub materials: BTreeMap<String, MaterialDesc>,
}

impl From<RenderSettings> for Change {
    /// The change to exactly these settings (lights, camera and materials
    /// unchanged).
    fn from(s: RenderSettings) -> Self {
        Self {
            method: Some(s.method),
            order: Some(s.order),
            shading: Some(s.shading),
            film: Some(s.film),
            reference: Some(s.reference),
            per_vertex: Some(s.per_vertex),
            brdf_window: Some(s.brdf_window),
            shadow_rays: Some(s.shadow_rays),
            ..Self::default()
        }
    }
}

impl Change {
    /// A change to SH method `method` at order `order` (an interactive
    /// loop's method switch).
    #[must_use]
    pub fn sh(method: ShMethod, order: usize) -> Self {
        Self { method: Some(Method::Sh(method)), order: Some(order), ..Self::default() }
    }

    /// Folds a later change into this one (the later wins field by field;
    /// materials merge by name).
    pub fn merge(&mut self, later: Self) {
        let Self {
            lights,
            camera,
            method,
            order,
            shading,
            film,
            reference,
            per_vertex,
            brdf_window,
            shadow_rays,
            materials,
        } = later;
        self.lights = lights.or(self.lights.take());
        self.camera = camera.or(self.camera.take());
        self.method = method.or(self.method);
        self.order = order.or(self.order);
        self.shading = shading.or(self.shading);
        self.film = film.or(self.film);
        self.reference = reference.or(self.reference);
        self.per_vertex = per_vertex.or(self.per_vertex);
        self.brdf_window = brdf_window.or(self.brdf_window);
        self.shadow_rays = shadow_rays.or(self.shadow_rays);
        self.materials.extend(materials);
    }

    /// Whether the change changes nothing.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// What a change invalidated, so that a shell can say what the next frame
/// costs (`renderer` module docs have the table).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Invalidated {
    /// The light cache: the next SH frame runs the light step of every seen point.
    pub light_cache: bool,
    /// The primary hits: the next frame traces them again.
    pub primary_hits: bool,
    /// At least one BRDF table: it is projected (or loaded) again.
    pub brdf_tables: bool,
    /// The radiance only: the next SH frame is a view step.
    pub view: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_round_trip_and_unknown_names_are_refused() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>(), Ok(m));
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), m);
        }
        assert_eq!("ratios".parse::<Method>(), Err(UnknownRenderMethod("ratios".into())));
        assert_eq!(Method::names(), ["reference", "bspvt", "wang", "unshadowed", "ratio", "hybrid"]);
        assert_eq!(Method::Ratio.light_method(), Some(ShMethod::Unshadowed));
        assert!(Method::Hybrid.needs_visibility() && !Method::Ratio.needs_visibility());
    }

    #[test]
    fn validation_names_the_field() {
        let ok = RenderSettings::default();
        assert_eq!(ok.validate(), Ok(()));
        let bad_order = RenderSettings { order: MAX_ORDER + 1, ..ok };
        assert_eq!(bad_order.validate(), Err(SettingsError::Order(MAX_ORDER + 1)));
        assert_eq!(RenderSettings { order: 0, ..ok }.validate(), Err(SettingsError::Order(0)));
        // The order is not checked for the reference, the spp is.
        let reference = RenderSettings { method: Method::Reference, order: 0, ..ok };
        assert_eq!(reference.validate(), Ok(()));
        let spp = RenderSettings { reference: ReferenceSettings { spp: 5, ..ok.reference }, ..reference };
        assert!(matches!(spp.validate(), Err(SettingsError::Spp(_))));
        let rays = RenderSettings { method: Method::Ratio, shadow_rays: 0, ..ok };
        assert_eq!(rays.validate(), Err(SettingsError::ShadowRays(Method::Ratio)));
        assert_eq!(RenderSettings { shadow_rays: 0, ..ok }.validate(), Ok(()), "only methods that cast rays need them");
        let film = RenderSettings { film: FilmSettings { samples: 3, ..ok.film }, ..ok };
        assert!(matches!(film.validate(), Err(SettingsError::PixelSamples(_))));
    }

    #[test]
    fn settings_take_the_fields_a_change_gives() {
        let s = RenderSettings::default();
        let c = Change { order: Some(16), shading: Some(ShadingMode::Pixel), ..Change::default() };
        assert_eq!(s.changed_by(&c), RenderSettings { order: 16, shading: ShadingMode::Pixel, ..s });
        assert_eq!(s.changed_by(&Change::default()), s);
        let other = RenderSettings { method: Method::Reference, per_vertex: true, order: 8, ..s };
        assert_eq!(s.changed_by(&Change::from(other)), other, "a change to settings gives those settings");
        assert!(Change::from(other).lights.is_none() && Change::from(other).materials.is_empty());
    }

    #[test]
    fn a_later_change_wins_field_by_field() {
        let mut a = Change { method: Some(Method::Reference), order: Some(8), ..Change::default() };
        a.merge(Change { order: Some(16), shading: Some(ShadingMode::Pixel), ..Change::default() });
        assert_eq!(a.method, Some(Method::Reference));
        assert_eq!(a.order, Some(16));
        assert_eq!(a.shading, Some(ShadingMode::Pixel));
        assert!(!a.is_empty());
        assert!(Change::default().is_empty());
    }
}
