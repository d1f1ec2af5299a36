//! The per-point SH methods (paper eq. 5 and its baselines, `docs/method.md`
//! §5–§6), **one module each**: the proposed [`bspvt`], the Wang et al.
//! baseline [`wang`] and the [`unshadowed`] floor. A module owns its
//! kernel (the data its light step reads), its checks, its per-chunk lanes
//! and what it contributes to the light step, behind [`LightMethod`]; the
//! shared SH machinery is [`sh`] (zonal kernels, lanes, the view step) and
//! the BSPVT integration plan [`plan`]. Whole frames over many points:
//! [`crate::render`].
//!
//! **Adding a method** is one module implementing [`LightMethod`] (with its
//! [`MethodInfo`]) and one line in the `register_methods!` invocation
//! below, which generates [`ShMethod`] (names, descriptions, roles, parsing)
//! and [`LightKernel`] (a method with its data, statically dispatched per
//! chunk of points: the hot loop is monomorphised for each method).

pub mod bspvt;
pub mod plan;
pub mod sh;
pub mod unshadowed;
pub mod wang;

use crate::render::RenderError;
use crate::visibility::LightVisibility;
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::sh::{GauntTable, MAX_ORDER};
use sh::{LightStepScratch, LightStepStats, ZonalLanes};

/// What a method is in comparisons: reports, benchmarks and bindings list
/// the registered methods by role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The method of the paper (or ours beyond it).
    Proposed,
    /// A published method we compare against.
    Baseline,
    /// A lower bound of cost (no visibility at all).
    Floor,
}

/// A method's name and what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodInfo {
    /// The CLI / report / Python / viewer name.
    pub name: &'static str,
    /// One line for `--help` and reports.
    pub description: &'static str,
    /// Its role in comparisons.
    pub role: Role,
}

/// What a kernel is made from: the precomputed visibility (if loaded) and
/// the order-dependent tables of the render order.
#[derive(Debug, Clone, Copy)]
pub struct MethodData<'a> {
    /// The loaded precomputation (trees, SH visibility) of each light:
    /// rays to infinity, or its plane's layer (`visibility::light_plane`).
    pub visibility: Option<LightVisibility<'a>>,
    /// The real Gaunt coefficients of the render order.
    pub gaunt: &'a GauntTable,
}

/// Precomputed data a method needs and does not have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MissingData {
    /// No precomputed visibility is loaded.
    #[error("no precomputed visibility is loaded")]
    Visibility,
    /// The loaded SH visibility is of too low an order (0: none).
    #[error("SH visibility of order {order} is needed, the precomputation has {have}")]
    ShVisibility {
        /// The render order.
        order: usize,
        /// The stored order.
        have: usize,
    },
}

/// One per-point SH method: the light step of a point for one light, split
/// into what every method shares (clipping to the horizon, the zonal sums,
/// their transform to SH in [`ZonalLanes`]) and what is the method's own.
///
/// Per chunk of points the frame driver calls, for each point and light
/// that reaches it, [`Self::zonal`], queues the zonal sums in the shared
/// lanes and then [`Self::queued`]; after the chunk's last point it flushes
/// the lanes (every SH vector is then written) and calls [`Self::finish`].
pub trait LightMethod<'a>: Sized + Sync {
    /// Its name, description and role.
    const INFO: MethodInfo;
    /// The method's own per-chunk buffers, kept in the frame driver's pool.
    type Lanes: Send + 'static;

    /// The kernel of this method from the loaded data.
    ///
    /// # Errors
    /// What is missing.
    fn from_data(data: MethodData<'a>, order: usize) -> Result<Self, MissingData>;

    /// Fresh lanes for SH order `order`.
    fn lanes(order: usize) -> Self::Lanes;

    /// Whether the kernel's data serves `points` shading points at `order`
    /// (the order itself is checked by the driver).
    ///
    /// # Errors
    /// Data for other points or of too low an order.
    fn check(&self, points: usize, order: usize) -> Result<(), RenderError>;

    /// The zonal sums of the light polygon `light` (world positions; the
    /// frame's light number `light_index`) as the method sees it from point
    /// `point` at `x` with fixed frame `frame`, left in
    /// [`LightStepScratch::zonal`].
    fn zonal(
        &self,
        point: usize,
        light_index: usize,
        x: DVec3,
        frame: &Frame,
        light: &[DVec3],
        step: &mut LightStepScratch,
    ) -> LightStepStats;

    /// The zonal sums of point `point` and light `light_index` went to
    /// `out[slot..slot + n²]` (written by the time [`Self::finish`] runs).
    fn queued(&self, lanes: &mut Self::Lanes, slot: usize, point: usize, light_index: usize) {
        let _ = (lanes, slot, point, light_index);
    }

    /// Finishes a chunk whose SH vectors are all in `out`.
    fn finish(&self, lanes: &mut Self::Lanes, out: &mut [f64]) {
        let _ = (lanes, out);
    }
}

/// The shared per-chunk buffers of the light step.
#[derive(Debug)]
pub struct SharedLanes {
    /// The geometry and integration buffers.
    pub step: LightStepScratch,
    /// Zonal sums waiting for their SH transform.
    pub zonal: ZonalLanes,
}

impl SharedLanes {
    /// Buffers for SH order `order`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        Self { step: LightStepScratch::new(order), zonal: ZonalLanes::new(order) }
    }
}

/// Checks that `order` is a supported SH order.
///
/// # Errors
/// [`RenderError::Order`].
pub fn check_order(order: usize) -> Result<(), RenderError> {
    if (1..=MAX_ORDER).contains(&order) { Ok(()) } else { Err(RenderError::Order(order)) }
}

/// Generates [`ShMethod`] and [`LightKernel`] from the list of method
/// modules: `Variant => module` registers `module::Kernel` under `Variant`.
macro_rules! register_methods {
    ($($(#[$doc:meta])* $variant:ident => $module:ident),* $(,)?) => {
        /// The per-point SH methods, in report order (generated by
        /// `register_methods!` from the method modules).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        #[serde(rename_all = "lowercase")]
        pub enum ShMethod {
            $($(#[$doc])* $variant,)*
        }

        impl ShMethod {
            /// Every method, in report order.
            pub const ALL: [Self; [$(stringify!($variant)),*].len()] = [$(Self::$variant),*];

            /// Its name, description and role.
            #[must_use]
            pub fn info(&self) -> MethodInfo {
                match self {
                    $(Self::$variant => <$module::Kernel<'static> as LightMethod<'static>>::INFO,)*
                }
            }
        }

        /// A method with the data its light step reads.
        #[derive(Debug, Clone, Copy)]
        pub enum LightKernel<'a> {
            $($(#[$doc])* $variant($module::Kernel<'a>),)*
        }

        impl<'a> LightKernel<'a> {
            /// The method this kernel runs.
            #[must_use]
            pub fn method(&self) -> ShMethod {
                match self {
                    $(Self::$variant(_) => ShMethod::$variant,)*
                }
            }

            /// The kernel of `method` from the loaded data.
            ///
            /// # Errors
            /// What the method needs and is not loaded.
            pub fn new(method: ShMethod, data: MethodData<'a>, order: usize) -> Result<Self, MissingData> {
                Ok(match method {
                    $(ShMethod::$variant => Self::$variant($module::Kernel::from_data(data, order)?),)*
                })
            }

            /// Checks the order and that the kernel's data serves `points`
            /// shading points at it.
            ///
            /// # Errors
            /// An order out of range, data for other points or of too low
            /// an order.
            pub fn check(&self, points: usize, order: usize) -> Result<(), RenderError> {
                check_order(order)?;
                match self {
                    $(Self::$variant(k) => k.check(points, order),)*
                }
            }

            /// Fresh lanes of this kernel's method, boxed for a pool.
            #[must_use]
            pub fn lanes(&self, order: usize) -> Box<dyn std::any::Any + Send> {
                match self {
                    $(Self::$variant(_) => Box::new(<$module::Kernel<'a> as LightMethod<'a>>::lanes(order)),)*
                }
            }

            /// Runs `f` with the concrete kernel (static dispatch: `f` is
            /// instantiated once per method).
            pub fn dispatch<R>(&self, f: impl KernelFn<'a, R>) -> R {
                match self {
                    $(Self::$variant(k) => f.call(k),)*
                }
            }
        }
    };
}

/// A computation generic over the method, for [`LightKernel::dispatch`].
pub trait KernelFn<'a, R> {
    /// Runs with the concrete kernel `kernel`.
    fn call<M: LightMethod<'a>>(self, kernel: &M) -> R;
}

register_methods! {
    /// Proposed: BSPVT visibility + SH BRDF (eq. 5).
    Bspvt => bspvt,
    /// Wang et al. baseline: SH visibility × SH BRDF × SH light (triple products).
    Wang => wang,
    /// The same SH shading with V ≡ 1 (the cost floor of any visibility method).
    Unshadowed => unshadowed,
}

impl ShMethod {
    /// The CLI / report name.
    #[must_use]
    pub fn name(&self) -> &'static str {
        self.info().name
    }

    /// One line for `--help` and reports.
    #[must_use]
    pub fn describe(&self) -> &'static str {
        self.info().description
    }

    /// Its role in comparisons.
    #[must_use]
    pub fn role(&self) -> Role {
        self.info().role
    }

    /// The registered methods of `role`, in report order.
    pub fn with_role(role: Role) -> impl Iterator<Item = Self> {
        Self::ALL.into_iter().filter(move |m| m.role() == role)
    }

    /// Every name, in report order.
    #[must_use]
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(Self::name).collect()
    }
}

impl std::fmt::Display for ShMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown method name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method `{0}` (expected {names})", names = ShMethod::names().join(", "))]
pub struct UnknownMethod(pub String);

impl std::str::FromStr for ShMethod {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_is_registered_once_with_its_own_name_and_a_role() {
        let names = ShMethod::names();
        assert_eq!(names, ["bspvt", "wang", "unshadowed"]);
        for m in ShMethod::ALL {
            assert_eq!(m.name().parse::<ShMethod>(), Ok(m));
        }
        assert_eq!(ShMethod::with_role(Role::Proposed).collect::<Vec<_>>(), [ShMethod::Bspvt]);
        assert_eq!(ShMethod::with_role(Role::Baseline).collect::<Vec<_>>(), [ShMethod::Wang]);
        assert_eq!(ShMethod::with_role(Role::Floor).collect::<Vec<_>>(), [ShMethod::Unshadowed]);
        let e = "ratio".parse::<ShMethod>().unwrap_err();
        assert_eq!(e.to_string(), "unknown method `ratio` (expected bspvt, wang, unshadowed)");
    }
}
