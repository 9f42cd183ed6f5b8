//! Typed settings of an IPOPT solve, with their ranges.

use serde::{Deserialize, Serialize};

use super::{IpoptError, IpoptOption, OptionValue};

/// The sparse symmetric indefinite solver IPOPT uses for its KKT systems.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// Ours: a multifrontal `LDLᵀ` with threshold pivoting and delayed
    /// pivots ([`crate::kkt`]), given to IPOPT through its MA27 interface
    /// (`linear_solver=ma27`).
    #[default]
    Multifrontal,
    /// MUMPS, the solver Debian's IPOPT is built with.
    Mumps,
}

/// Settings of an IPOPT solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IpoptSettings {
    /// Convergence tolerance (IPOPT `tol`, scaled NLP error, > 0). Default `1e-8`.
    pub ipopt_tol: f64,
    /// Absolute tolerance on the constraint violation at convergence (IPOPT
    /// `constr_viol_tol`, > 0). Default `1e-8` (IPOPT's own is 1e-4).
    pub ipopt_constr_viol_tol: f64,
    /// Constraint violation allowed for IPOPT's "solved to acceptable level"
    /// exit (IPOPT `acceptable_constr_viol_tol`, > 0). Default `1e-7` (IPOPT's own is 1e-2).
    pub ipopt_acceptable_constr_viol_tol: f64,
    /// IPOPT `bound_relax_factor` (≥ 0). Default `0`: IPOPT's own 1e-8
    /// relaxes bounds and then clips the returned point back into them,
    /// which moves steps at `h_min` and leaves constraint violations of
    /// ~1e-6 on the defects next to them.
    pub ipopt_bound_relax_factor: f64,
    /// Barrier update (IPOPT `mu_strategy`): `"adaptive"` (default; on the
    /// paper tasks 48/54 iterations against 50/85 for IPOPT's own
    /// `"monotone"`, same optimum) or `"monotone"`.
    pub ipopt_mu_strategy: String,
    /// MUMPS fill-reducing ordering (IPOPT `mumps_pivot_order`, 0–7), used
    /// when MUMPS is the linear solver. Default `0`, approximate minimum
    /// degree: on the paper tasks its factorizations are 10–13% faster than
    /// IPOPT's own `7` (automatic choice), and its analysis is the
    /// cheapest, which counts in re-plans.
    pub ipopt_mumps_pivot_order: i32,
    /// The sparse linear solver for IPOPT's KKT systems. Default
    /// [`LinearSolver::Multifrontal`].
    pub ipopt_linear_solver: LinearSolver,
    /// Iteration limit (IPOPT `max_iter`, at most `i32::MAX`). Default `3000`.
    pub ipopt_max_iter: usize,
    /// Console verbosity (IPOPT `print_level`, 0–12; 0 prints nothing). Default `0`.
    pub ipopt_print_level: i32,
    /// Time limit of one solve in seconds (> 0), or `None` for none: a
    /// wall-clock deadline from the solve's start, checked at every
    /// iteration and inside them, reported as `Time_Limit_Exceeded`. (Not
    /// IPOPT's `max_cpu_time`, which counts the whole process's CPU time
    /// and so would shorten a solve running beside others.) Default `None`.
    pub ipopt_max_cpu_time: Option<f64>,
    /// Extra options passed verbatim to IPOPT after all others (so they
    /// override them). Default empty.
    pub ipopt_options: Vec<IpoptOption>,
}

impl Default for IpoptSettings {
    fn default() -> Self {
        Self {
            ipopt_tol: 1e-8,
            ipopt_constr_viol_tol: 1e-8,
            ipopt_acceptable_constr_viol_tol: 1e-7,
            ipopt_bound_relax_factor: 0.0,
            ipopt_mu_strategy: "adaptive".to_string(),
            ipopt_mumps_pivot_order: 0,
            ipopt_linear_solver: LinearSolver::default(),
            ipopt_max_iter: 3000,
            ipopt_print_level: 0,
            ipopt_max_cpu_time: None,
            ipopt_options: Vec::new(),
        }
    }
}

impl IpoptSettings {
    /// Checks every field's range (IPOPT itself still checks option keys
    /// and values when they are set).
    ///
    /// # Errors
    /// [`IpoptError::InvalidSetting`] naming the first bad field.
    pub fn validate(&self) -> Result<(), IpoptError> {
        let bad = |name, reason: String| Err(IpoptError::InvalidSetting { name, reason });
        if !(self.ipopt_tol.is_finite() && self.ipopt_tol > 0.0) {
            return bad(
                "ipopt_tol",
                format!("must be finite and > 0, got {}", self.ipopt_tol),
            );
        }
        if !(self.ipopt_constr_viol_tol.is_finite() && self.ipopt_constr_viol_tol > 0.0) {
            return bad(
                "ipopt_constr_viol_tol",
                format!("must be finite and > 0, got {}", self.ipopt_constr_viol_tol),
            );
        }
        if !(self.ipopt_acceptable_constr_viol_tol.is_finite()
            && self.ipopt_acceptable_constr_viol_tol > 0.0)
        {
            return bad(
                "ipopt_acceptable_constr_viol_tol",
                format!(
                    "must be finite and > 0, got {}",
                    self.ipopt_acceptable_constr_viol_tol
                ),
            );
        }
        if !(self.ipopt_bound_relax_factor.is_finite() && self.ipopt_bound_relax_factor >= 0.0) {
            return bad(
                "ipopt_bound_relax_factor",
                format!(
                    "must be finite and >= 0, got {}",
                    self.ipopt_bound_relax_factor
                ),
            );
        }
        if !(0..=7).contains(&self.ipopt_mumps_pivot_order) {
            return bad(
                "ipopt_mumps_pivot_order",
                format!("must be in 0..=7, got {}", self.ipopt_mumps_pivot_order),
            );
        }
        if !matches!(self.ipopt_mu_strategy.as_str(), "adaptive" | "monotone") {
            return bad(
                "ipopt_mu_strategy",
                format!(
                    "must be \"adaptive\" or \"monotone\", got {:?}",
                    self.ipopt_mu_strategy
                ),
            );
        }
        if i32::try_from(self.ipopt_max_iter).is_err() {
            return bad(
                "ipopt_max_iter",
                format!("must be at most {}, got {}", i32::MAX, self.ipopt_max_iter),
            );
        }
        if !(0..=12).contains(&self.ipopt_print_level) {
            return bad(
                "ipopt_print_level",
                format!("must be in 0..=12, got {}", self.ipopt_print_level),
            );
        }
        if let Some(t) = self.ipopt_max_cpu_time {
            if !(t.is_finite() && t > 0.0) {
                return bad(
                    "ipopt_max_cpu_time",
                    format!("must be finite and > 0, got {t}"),
                );
            }
        }
        for option in &self.ipopt_options {
            let nul = option.key.contains('\0')
                || matches!(&option.value, OptionValue::Str(s) if s.contains('\0'));
            if option.key.trim().is_empty() || nul {
                return bad(
                    "ipopt_options",
                    format!("`{option}`: key must be non-empty and free of NUL bytes"),
                );
            }
            if matches!(option.value, OptionValue::Num(v) if v.is_nan()) {
                return bad("ipopt_options", format!("`{}`: value is NaN", option.key));
            }
        }
        Ok(())
    }

    /// The linear solver a solve uses: an `ipopt_options` entry
    /// `linear_solver` overrides [`IpoptSettings::ipopt_linear_solver`]
    /// (`"mumps"` is [`LinearSolver::Mumps`], `"ma27"` is ours, the only
    /// MA27 there is here); `None` for another name, which goes to IPOPT
    /// as given.
    pub fn linear_solver(&self) -> Option<LinearSolver> {
        let given = self
            .ipopt_options
            .iter()
            .rev()
            .find(|o| o.key.trim() == "linear_solver");
        match given.map(|o| &o.value) {
            None => Some(self.ipopt_linear_solver),
            Some(OptionValue::Str(name)) if name.trim() == "mumps" => Some(LinearSolver::Mumps),
            Some(OptionValue::Str(name)) if name.trim() == "ma27" => {
                Some(LinearSolver::Multifrontal)
            }
            Some(_) => None,
        }
    }
}
