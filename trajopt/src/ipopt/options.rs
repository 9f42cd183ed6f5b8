//! Extra IPOPT options (`--ipopt key=value`): parsed, typed, passed verbatim.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::IpoptError;

/// The value of an extra IPOPT option.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OptionValue {
    /// An integer option, e.g. `max_iter`.
    Int(i32),
    /// A numeric option, e.g. `tol`.
    Num(f64),
    /// A string option, e.g. `mu_strategy`.
    Str(String),
}

impl fmt::Display for OptionValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionValue::Int(v) => write!(f, "{v}"),
            OptionValue::Num(v) => write!(f, "{v:e}"),
            OptionValue::Str(v) => f.write_str(v),
        }
    }
}

/// One extra IPOPT option, passed to IPOPT verbatim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IpoptOption {
    /// IPOPT's option name, e.g. `mu_strategy`.
    pub key: String,
    /// The option's value.
    pub value: OptionValue,
}

impl IpoptOption {
    /// Parses `key=value` (whitespace around either is trimmed). The value is
    /// an [`OptionValue::Int`] if it parses as `i32`, else an
    /// [`OptionValue::Num`] if it parses as a finite `f64`, else an
    /// [`OptionValue::Str`].
    ///
    /// # Errors
    /// [`IpoptError::MalformedOption`] naming the text if there is no `=`,
    /// or the key or the value is empty.
    pub fn parse(text: &str) -> Result<Self, IpoptError> {
        let malformed = |reason| IpoptError::MalformedOption {
            text: text.to_owned(),
            reason,
        };
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| malformed("expected key=value"))?;
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(malformed("empty key"));
        }
        if value.is_empty() {
            return Err(malformed("empty value"));
        }
        let value = if let Ok(v) = value.parse::<i32>() {
            OptionValue::Int(v)
        } else if let Some(v) = value.parse::<f64>().ok().filter(|v| v.is_finite()) {
            OptionValue::Num(v)
        } else {
            OptionValue::Str(value.to_owned())
        };
        Ok(Self {
            key: key.to_owned(),
            value,
        })
    }
}

/// The IPOPT options a stored document (a `plan.json`) may carry: numeric
/// options of the algorithm (tolerances, barrier and bound-push
/// parameters, iteration limits, MUMPS's pivoting), each with the values
/// IPOPT itself then checks, and a few string options from a fixed set of
/// values. Nothing that names a file (`output_file`, `option_file_name`,
/// `file_print_level`, ...), and nothing that can make a solve allocate
/// without bound (`mumps_mem_percent`), is here: a plan received from
/// someone else must not be able to write or read a file, or exhaust
/// memory, when it is evaluated. A key is a name; `None` means any number,
/// `Some(values)` one of those strings.
pub const STORED_OPTIONS: &[(&str, Option<&[&str]>)] = &[
    ("tol", None),
    ("max_iter", None),
    ("acceptable_tol", None),
    ("acceptable_iter", None),
    ("constr_viol_tol", None),
    ("dual_inf_tol", None),
    ("compl_inf_tol", None),
    ("acceptable_constr_viol_tol", None),
    ("acceptable_dual_inf_tol", None),
    ("acceptable_compl_inf_tol", None),
    ("acceptable_obj_change_tol", None),
    ("mu_init", None),
    ("mu_min", None),
    ("mu_max", None),
    ("mu_target", None),
    ("mu_linear_decrease_factor", None),
    ("mu_superlinear_decrease_power", None),
    ("bound_push", None),
    ("bound_frac", None),
    ("slack_bound_push", None),
    ("slack_bound_frac", None),
    ("bound_relax_factor", None),
    ("warm_start_bound_push", None),
    ("warm_start_bound_frac", None),
    ("warm_start_mult_bound_push", None),
    ("warm_start_slack_bound_push", None),
    ("warm_start_slack_bound_frac", None),
    ("warm_start_mult_init_max", None),
    ("nlp_scaling_max_gradient", None),
    ("obj_scaling_factor", None),
    ("max_soc", None),
    ("kappa_d", None),
    ("print_level", None),
    ("mumps_pivot_order", None),
    ("mumps_permuting_scaling", None),
    ("mumps_scaling", None),
    ("mumps_pivtol", None),
    ("mumps_pivtolmax", None),
    ("linear_solver", Some(&["ma27", "mumps"])),
    ("mu_strategy", Some(&["adaptive", "monotone"])),
    ("warm_start_init_point", Some(&["yes", "no"])),
    ("mehrotra_algorithm", Some(&["yes", "no"])),
    ("linear_system_scaling", Some(&["none"])),
];

/// Checks an option read from a stored document against
/// [`STORED_OPTIONS`]: its key must be listed, a numeric key must have a
/// number, a string key one of its values.
///
/// # Errors
/// What was expected instead, in words.
pub fn check_stored_option(option: &IpoptOption) -> Result<(), String> {
    let key = option.key.as_str();
    let Some((_, values)) = STORED_OPTIONS.iter().find(|(k, _)| *k == key) else {
        return Err(
            "an IPOPT option a plan may carry: a numeric solver option (tol, \
             constr_viol_tol, max_iter, mu_init, bound_push, ...) or one of linear_solver, \
             mu_strategy, warm_start_init_point, mehrotra_algorithm, linear_system_scaling; \
             never an option that reads or writes a file"
                .to_owned(),
        );
    };
    match (values, &option.value) {
        (None, OptionValue::Int(_)) => Ok(()),
        (None, OptionValue::Num(v)) if v.is_finite() => Ok(()),
        (None, _) => Err(format!("a finite number for `{key}`")),
        (Some(allowed), OptionValue::Str(s)) if allowed.contains(&s.as_str()) => Ok(()),
        (Some(allowed), _) => Err(format!(
            "one of {} for `{key}`",
            allowed
                .iter()
                .map(|a| format!("{a:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

impl FromStr for IpoptOption {
    type Err = IpoptError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Self::parse(text)
    }
}

impl fmt::Display for IpoptOption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn option(key: &str, value: OptionValue) -> IpoptOption {
        IpoptOption {
            key: key.to_owned(),
            value,
        }
    }

    #[test]
    fn stored_options_are_numeric_solver_options_never_files() {
        assert!(check_stored_option(&option("tol", OptionValue::Num(1e-6))).is_ok());
        assert!(check_stored_option(&option("max_iter", OptionValue::Int(50))).is_ok());
        assert!(
            check_stored_option(&option("linear_solver", OptionValue::Str("mumps".into()))).is_ok()
        );
        for key in [
            "output_file",
            "option_file_name",
            "file_print_level",
            "print_options_documentation",
            "mumps_mem_percent",
            "bogus",
        ] {
            let e = check_stored_option(&option(key, OptionValue::Str("x".into()))).expect_err(key);
            assert!(
                e.contains("never an option that reads or writes a file"),
                "{key}: {e}"
            );
        }
        let e = check_stored_option(&option("tol", OptionValue::Str("x".into()))).expect_err("str");
        assert_eq!(e, "a finite number for `tol`");
        let e = check_stored_option(&option("linear_solver", OptionValue::Str("ma57".into())))
            .expect_err("ma57");
        assert_eq!(e, "one of \"ma27\", \"mumps\" for `linear_solver`");
    }
}
