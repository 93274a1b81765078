//! Validation of the OCP's settings ([`OcpOptions::validate`]) and a validated builder
//! ([`OcpOptionsBuilder`]): an unusable setting gives an [`OcpOptionsError`] naming the field,
//! never a panic or a silent clamp. [`super::solve_ocp`] and [`super::solve_connector`] validate
//! the options they are given, so a struct literal is checked too.

use std::time::Instant;

use super::OcpOptions;

/// An unusable [`OcpOptions`] setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("options.{field}: {what}")]
pub struct OcpOptionsError {
    /// The field's name.
    pub field: &'static str,
    /// What is wrong, with the value.
    pub what: String,
}

fn err(field: &'static str, what: String) -> Result<(), OcpOptionsError> {
    Err(OcpOptionsError { field, what })
}

fn positive(field: &'static str, v: f64) -> Result<(), OcpOptionsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        err(field, format!("must be finite and > 0, got {v}"))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), OcpOptionsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        err(field, format!("must be finite and >= 0, got {v}"))
    }
}

fn at_least_one(field: &'static str, v: usize) -> Result<(), OcpOptionsError> {
    if v >= 1 {
        Ok(())
    } else {
        err(field, "must be >= 1, got 0".into())
    }
}

impl OcpOptions {
    /// A builder starting from [`OcpOptions::default`].
    pub fn builder() -> OcpOptionsBuilder {
        OcpOptionsBuilder(OcpOptions::default())
    }

    /// Checks every setting; the error names the first unusable field.
    pub fn validate(&self) -> Result<(), OcpOptionsError> {
        at_least_one("max_sqp_iterations", self.max_sqp_iterations)?;
        positive("tol_feasibility", self.tol_feasibility)?;
        positive("tol_optimality", self.tol_optimality)?;
        non_negative("weight_a", self.weight_a)?;
        non_negative("weight_omega", self.weight_omega)?;
        if !(1..=64).contains(&self.rk4_substeps) {
            err(
                "rk4_substeps",
                format!("must be in 1..=64, got {}", self.rk4_substeps),
            )?;
        }
        positive("t_f_min_s", self.t_f_min_s)?;
        if !(self.t_f_max_s.is_finite() && self.t_f_max_s > self.t_f_min_s) {
            err(
                "t_f_max_s",
                format!(
                    "must be finite and > t_f_min_s = {}, got {}",
                    self.t_f_min_s, self.t_f_max_s
                ),
            )?;
        }
        positive("trust_region_min", self.trust_region_min)?;
        positive("trust_region_initial", self.trust_region_initial)?;
        positive("trust_region_max", self.trust_region_max)?;
        if !(self.trust_region_min <= self.trust_region_initial
            && self.trust_region_initial <= self.trust_region_max)
        {
            err(
                "trust_region_initial",
                format!(
                    "must lie in [trust_region_min, trust_region_max] = [{}, {}], got {}",
                    self.trust_region_min, self.trust_region_max, self.trust_region_initial
                ),
            )?;
        }
        positive("penalty_initial", self.penalty_initial)?;
        positive("penalty_max", self.penalty_max)?;
        if self.penalty_max < self.penalty_initial {
            err(
                "penalty_max",
                format!(
                    "must be >= penalty_initial = {}, got {}",
                    self.penalty_initial, self.penalty_max
                ),
            )?;
        }
        non_negative("hessian_proximal", self.hessian_proximal)?;
        positive("qp_tol_gap", self.qp_tol_gap)?;
        non_negative("hard_qp_below_violation", self.hard_qp_below_violation)?;
        if self.qp_max_iterations == 0 {
            err("qp_max_iterations", "must be >= 1, got 0".into())?;
        }
        non_negative("tol_objective_change", self.tol_objective_change)?;
        at_least_one("flat_steps_to_converge", self.flat_steps_to_converge)?;
        at_least_one(
            "max_failed_steps_when_feasible",
            self.max_failed_steps_when_feasible,
        )?;
        if !(self.soc_below_rho.is_finite() && (0.0..=1.0).contains(&self.soc_below_rho)) {
            err(
                "soc_below_rho",
                format!("must lie in [0, 1], got {}", self.soc_below_rho),
            )?;
        }
        if !(self.penalty_saturation > 0.0 && self.penalty_saturation <= 1.0) {
            err(
                "penalty_saturation",
                format!("must lie in (0, 1], got {}", self.penalty_saturation),
            )?;
        }
        if !(self.penalty_growth.is_finite() && self.penalty_growth > 1.0) {
            err(
                "penalty_growth",
                format!("must be finite and > 1, got {}", self.penalty_growth),
            )?;
        }
        if !(self.reject_shrink > 0.0 && self.reject_shrink < 1.0) {
            err(
                "reject_shrink",
                format!("must lie in (0, 1), got {}", self.reject_shrink),
            )?;
        }
        Ok(())
    }
}

/// Builds validated [`OcpOptions`]: start from [`OcpOptions::builder`], set fields, then
/// [`OcpOptionsBuilder::build`] checks them all.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpOptionsBuilder(OcpOptions);

macro_rules! setters {
    ($($name:ident: $ty:ty),* $(,)?) => {
        impl OcpOptionsBuilder {
            $(
                #[doc = concat!("Sets [`OcpOptions::", stringify!($name), "`].")]
                pub fn $name(mut self, value: $ty) -> Self {
                    self.0.$name = value;
                    self
                }
            )*
        }
    };
}

setters! {
    max_sqp_iterations: usize,
    tol_feasibility: f64,
    tol_optimality: f64,
    weight_a: f64,
    weight_omega: f64,
    rk4_substeps: usize,
    fix_last_interval_control: bool,
    t_f_min_s: f64,
    t_f_max_s: f64,
    trust_region_initial: f64,
    trust_region_max: f64,
    trust_region_min: f64,
    penalty_initial: f64,
    penalty_max: f64,
    hessian_proximal: f64,
    deadline: Option<Instant>,
    rebuild_qp_every_iteration: bool,
    qp_iterative_refinement: bool,
    qp_tol_gap: f64,
    hard_qp_below_violation: f64,
    hard_qp_drops_box_slacks: bool,
    qp_max_iterations: u32,
    tol_objective_change: f64,
    flat_steps_to_converge: usize,
    max_failed_steps_when_feasible: usize,
    free_boundary_steps: bool,
    max_infeasible_stalls: usize,
    soc_below_rho: f64,
    penalty_saturation: f64,
    penalty_growth: f64,
    reject_shrink: f64,
    filter_acceptance: bool,
}

impl OcpOptionsBuilder {
    /// Starts from `base` instead of the defaults.
    pub fn from_options(base: OcpOptions) -> Self {
        Self(base)
    }

    /// The options, when every setting is usable.
    pub fn build(self) -> Result<OcpOptions, OcpOptionsError> {
        self.0.validate()?;
        Ok(self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_build_and_bad_settings_name_their_field() {
        assert_eq!(
            OcpOptions::builder().build().unwrap(),
            OcpOptions::default()
        );
        let b = OcpOptions::builder()
            .rk4_substeps(2)
            .free_boundary_steps(true)
            .build()
            .unwrap();
        assert_eq!((b.rk4_substeps, b.free_boundary_steps), (2, true));
        let cases: Vec<(OcpOptionsBuilder, &str)> = vec![
            (
                OcpOptions::builder().max_sqp_iterations(0),
                "max_sqp_iterations",
            ),
            (
                OcpOptions::builder().tol_feasibility(f64::NAN),
                "tol_feasibility",
            ),
            (OcpOptions::builder().weight_a(-1.0), "weight_a"),
            (OcpOptions::builder().rk4_substeps(0), "rk4_substeps"),
            (OcpOptions::builder().rk4_substeps(65), "rk4_substeps"),
            (OcpOptions::builder().t_f_max_s(0.01), "t_f_max_s"),
            (
                OcpOptions::builder().trust_region_initial(1e3),
                "trust_region_initial",
            ),
            (OcpOptions::builder().penalty_max(1.0), "penalty_max"),
            (
                OcpOptions::builder().qp_max_iterations(0),
                "qp_max_iterations",
            ),
            (
                OcpOptions::builder().flat_steps_to_converge(0),
                "flat_steps_to_converge",
            ),
            (OcpOptions::builder().soc_below_rho(2.0), "soc_below_rho"),
            (
                OcpOptions::builder().penalty_saturation(0.0),
                "penalty_saturation",
            ),
            (OcpOptions::builder().penalty_growth(1.0), "penalty_growth"),
            (OcpOptions::builder().reject_shrink(1.0), "reject_shrink"),
            (
                OcpOptions::builder().qp_tol_gap(f64::INFINITY),
                "qp_tol_gap",
            ),
        ];
        for (b, field) in cases {
            let e = b.build().unwrap_err();
            assert_eq!(e.field, field, "{e}");
            assert!(
                e.to_string().starts_with(&format!("options.{field}:")),
                "{e}"
            );
        }
    }
}
