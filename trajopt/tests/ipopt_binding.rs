//! Tests of the IPOPT binding (`trajopt::ipopt`) on small reference problems.
//!
//! MUMPS is not thread-safe; `solve` holds a process-wide lock, which
//! serialises these tests.

use std::env;
use std::fs;
use std::process::Command;

use trajopt::{solve, IpoptError, IpoptOption, IpoptSettings, Nlp, OptionValue, SolveStatus};

/// HS071 optimum (Hock & Schittkowski problem 71).
const HS071_F: f64 = 17.014_017_127_073_5;
const HS071_X: [f64; 4] = [1.0, 4.742_999_64, 3.821_149_98, 1.379_408_29];

/// Hock–Schittkowski 71:
/// min x1 x4 (x1 + x2 + x3) + x3  s.t.  x1 x2 x3 x4 >= 25,  Σ xᵢ² = 40,  1 <= x <= 5.
struct Hs071 {
    start: [f64; 4],
    /// Warm-start multipliers `(lambda, z_lower, z_upper)`.
    multipliers: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl Hs071 {
    fn new() -> Self {
        Self {
            start: [1.0, 5.0, 5.0, 1.0],
            multipliers: None,
        }
    }
}

impl Nlp for Hs071 {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(1.0);
        upper.fill(5.0);
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&[25.0, 40.0]);
        upper.copy_from_slice(&[f64::INFINITY, 40.0]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.start);
    }
    fn initial_multipliers(
        &self,
        lambda: &mut [f64],
        z_lower: &mut [f64],
        z_upper: &mut [f64],
    ) -> bool {
        let Some((l, zl, zu)) = &self.multipliers else {
            return false;
        };
        lambda.copy_from_slice(l);
        z_lower.copy_from_slice(zl);
        z_upper.copy_from_slice(zu);
        true
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
    }
    fn objective_gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad[0] = x[0] * x[3] + x[3] * (x[0] + x[1] + x[2]);
        grad[1] = x[0] * x[3];
        grad[2] = x[0] * x[3] + 1.0;
        grad[3] = x[0] * (x[0] + x[1] + x[2]);
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x.iter().map(|v| v * v).sum();
    }
    fn jacobian_nonzeros(&self) -> usize {
        8
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        for k in 0..8 {
            rows[k] = k / 4;
            cols[k] = k % 4;
        }
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        values[0] = x[1] * x[2] * x[3];
        values[1] = x[0] * x[2] * x[3];
        values[2] = x[0] * x[1] * x[3];
        values[3] = x[0] * x[1] * x[2];
        for j in 0..4 {
            values[4 + j] = 2.0 * x[j];
        }
    }
    fn hessian_nonzeros(&self) -> usize {
        10
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut k = 0;
        for r in 0..4 {
            for c in 0..=r {
                rows[k] = r;
                cols[k] = c;
                k += 1;
            }
        }
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], v: &mut [f64]) {
        // Order: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3).
        v[0] = sigma * 2.0 * x[3] + lambda[1] * 2.0;
        v[1] = sigma * x[3] + lambda[0] * x[2] * x[3];
        v[2] = lambda[1] * 2.0;
        v[3] = sigma * x[3] + lambda[0] * x[1] * x[3];
        v[4] = lambda[0] * x[0] * x[3];
        v[5] = lambda[1] * 2.0;
        v[6] = sigma * (2.0 * x[0] + x[1] + x[2]) + lambda[0] * x[1] * x[2];
        v[7] = sigma * x[0] + lambda[0] * x[0] * x[2];
        v[8] = sigma * x[0] + lambda[0] * x[0] * x[1];
        v[9] = lambda[1] * 2.0;
    }
}

/// min x + y  s.t.  x² + y² <= 1,  x + y >= 3: no feasible point.
struct Infeasible;

impl Nlp for Infeasible {
    fn num_variables(&self) -> usize {
        2
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(f64::NEG_INFINITY);
        upper.fill(f64::INFINITY);
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&[f64::NEG_INFINITY, 3.0]);
        upper.copy_from_slice(&[1.0, f64::INFINITY]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[0.5, 0.0]);
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        x[0] + x[1]
    }
    fn objective_gradient(&mut self, _x: &[f64], grad: &mut [f64]) {
        grad.fill(1.0);
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x[0] * x[0] + x[1] * x[1];
        g[1] = x[0] + x[1];
    }
    fn jacobian_nonzeros(&self) -> usize {
        4
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&[0, 0, 1, 1]);
        cols.copy_from_slice(&[0, 1, 0, 1]);
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&[2.0 * x[0], 2.0 * x[1], 1.0, 1.0]);
    }
    fn hessian_nonzeros(&self) -> usize {
        2
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&[0, 1]);
        cols.copy_from_slice(&[0, 1]);
    }
    fn hessian_values(&mut self, _x: &[f64], _sigma: f64, lambda: &[f64], values: &mut [f64]) {
        values.fill(2.0 * lambda[0]);
    }
}

/// min x − ln x (minimum at x = 1) with no bounds: from x = 10 the first
/// Newton step lands at x < 0, where the objective is NaN. `panic_at`, if
/// set, panics on that evaluation count.
struct LogBarrier {
    evaluations: usize,
    panic_at: Option<usize>,
    /// Whether IPOPT tried a point where the objective is NaN.
    saw_nan: bool,
}

impl LogBarrier {
    fn new(panic_at: Option<usize>) -> Self {
        Self {
            evaluations: 0,
            panic_at,
            saw_nan: false,
        }
    }
}

impl Nlp for LogBarrier {
    fn num_variables(&self) -> usize {
        1
    }
    fn num_constraints(&self) -> usize {
        0
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(f64::NEG_INFINITY);
        upper.fill(f64::INFINITY);
    }
    fn constraint_bounds(&self, _lower: &mut [f64], _upper: &mut [f64]) {}
    fn initial_point(&self, x: &mut [f64]) {
        x[0] = 10.0;
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        self.evaluations += 1;
        if self.panic_at == Some(self.evaluations) {
            panic!("objective panicked on purpose");
        }
        let f = x[0] - x[0].ln();
        self.saw_nan |= f.is_nan();
        f
    }
    fn objective_gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad[0] = 1.0 - 1.0 / x[0];
    }
    fn constraints(&mut self, _x: &[f64], _g: &mut [f64]) {}
    fn jacobian_nonzeros(&self) -> usize {
        0
    }
    fn jacobian_structure(&self, _rows: &mut [usize], _cols: &mut [usize]) {}
    fn jacobian_values(&mut self, _x: &[f64], _values: &mut [f64]) {}
    fn hessian_nonzeros(&self) -> usize {
        1
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows[0] = 0;
        cols[0] = 0;
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, _lambda: &[f64], values: &mut [f64]) {
        values[0] = sigma / (x[0] * x[0]);
    }
}

fn option(key: &str, value: OptionValue) -> IpoptOption {
    IpoptOption {
        key: key.to_owned(),
        value,
    }
}

#[test]
fn hs071_reaches_reference_optimum_with_ipopt_iteration_count() {
    let log = env::temp_dir().join(format!("volley_ipopt_hs071_{}.txt", std::process::id()));
    let settings = IpoptSettings {
        ipopt_options: vec![
            option("output_file", OptionValue::Str(log.display().to_string())),
            option("file_print_level", OptionValue::Int(5)),
        ],
        ..IpoptSettings::default()
    };
    let solution = solve(&mut Hs071::new(), &settings).expect("IPOPT runs");
    let report = fs::read_to_string(&log).expect("IPOPT wrote its output file");
    let _ = fs::remove_file(&log);

    assert_eq!(solution.status, SolveStatus::Solved);
    assert_eq!(solution.raw_status, 0);
    assert_eq!(solution.status_name, "Solve_Succeeded");
    assert!(
        (solution.objective - HS071_F).abs() < 1e-6,
        "f = {}",
        solution.objective
    );
    for (x, x_ref) in solution.x.iter().zip(HS071_X) {
        assert!((x - x_ref).abs() < 1e-6, "x = {:?}", solution.x);
    }
    assert!(
        solution.max_violation < 1e-6,
        "violation {}",
        solution.max_violation
    );
    assert_eq!(solution.constraints.len(), 2);
    assert!((solution.constraints[1] - 40.0).abs() < 1e-6);
    // Multipliers as published with IPOPT's hs071 example.
    assert!(
        (solution.lambda[0] + 0.552_293_6).abs() < 1e-5,
        "{:?}",
        solution.lambda
    );
    assert!(
        (solution.lambda[1] - 0.161_468_5).abs() < 1e-5,
        "{:?}",
        solution.lambda
    );
    assert!(
        (solution.z_lower[0] - 1.087_872).abs() < 1e-5,
        "{:?}",
        solution.z_lower
    );
    assert!(solution.seconds > 0.0);

    let reported: usize = report
        .lines()
        .find_map(|line| line.strip_prefix("Number of Iterations....:"))
        .and_then(|n| n.trim().parse().ok())
        .expect("iteration count in IPOPT's output");
    assert!(solution.iterations > 0);
    assert_eq!(solution.iterations, reported);
}

#[test]
fn infeasible_problem_reports_infeasible() {
    let solution = solve(&mut Infeasible, &IpoptSettings::default()).expect("IPOPT runs");
    assert_eq!(
        solution.status,
        SolveStatus::Infeasible,
        "{}",
        solution.status_name
    );
    assert_eq!(solution.status_name, "Infeasible_Problem_Detected");
    assert_eq!(solution.raw_status, 2);
    assert!(
        solution.max_violation > 0.5,
        "violation {}",
        solution.max_violation
    );
    assert!(solution.worst_constraint.is_some());
}

#[test]
fn max_iter_two_is_an_iteration_limit() {
    let settings = IpoptSettings {
        ipopt_max_iter: 2,
        ..IpoptSettings::default()
    };
    let solution = solve(&mut Hs071::new(), &settings).expect("IPOPT runs");
    assert_eq!(solution.status, SolveStatus::IterationLimit);
    assert_eq!(solution.status_name, "Maximum_Iterations_Exceeded");
    assert_eq!(solution.iterations, 2);
    assert_eq!(solution.x.len(), 4);
}

#[test]
fn rejected_options_are_errors_naming_the_option() {
    for bad in ["no_such_option_xyz=3", "mu_strategy=sideways", "tol=-1"] {
        let settings = IpoptSettings {
            ipopt_options: vec![IpoptOption::parse(bad).expect("well-formed")],
            ..IpoptSettings::default()
        };
        let err = solve(&mut Hs071::new(), &settings).expect_err(bad);
        let key = bad.split('=').next().unwrap_or_default();
        assert!(
            matches!(&err, IpoptError::OptionRejected { key: k, .. } if k == key),
            "{err:?}"
        );
        assert!(err.to_string().contains(key), "{err}");
    }
}

#[test]
fn integer_text_for_a_numeric_option_is_accepted() {
    let settings = IpoptSettings {
        ipopt_options: vec![IpoptOption::parse("acceptable_tol=1").expect("well-formed")],
        ..IpoptSettings::default()
    };
    let solution = solve(&mut Hs071::new(), &settings).expect("IPOPT runs");
    assert_eq!(solution.status, SolveStatus::Solved);
}

#[test]
fn warm_start_from_the_optimum_takes_fewer_iterations() {
    let cold = solve(&mut Hs071::new(), &IpoptSettings::default()).expect("IPOPT runs");
    assert_eq!(cold.status, SolveStatus::Solved);

    let mut start = [0.0; 4];
    start.copy_from_slice(&cold.x);
    let mut warm_problem = Hs071 {
        start,
        multipliers: Some((
            cold.lambda.clone(),
            cold.z_lower.clone(),
            cold.z_upper.clone(),
        )),
    };
    let warm = solve(&mut warm_problem, &IpoptSettings::default()).expect("IPOPT runs");
    assert_eq!(warm.status, SolveStatus::Solved);
    assert!((warm.objective - HS071_F).abs() < 1e-6);
    assert!(
        warm.iterations < cold.iterations,
        "warm {} vs cold {}",
        warm.iterations,
        cold.iterations
    );
}

#[test]
fn non_finite_objective_makes_ipopt_backtrack() {
    let mut problem = LogBarrier::new(None);
    let solution = solve(&mut problem, &IpoptSettings::default()).expect("IPOPT runs");
    assert_eq!(
        solution.status,
        SolveStatus::Solved,
        "{}",
        solution.status_name
    );
    assert!(problem.saw_nan, "IPOPT never tried x < 0");
    assert!((solution.x[0] - 1.0).abs() < 1e-6, "x = {:?}", solution.x);
    assert!(solution.constraints.is_empty());
    assert_eq!(solution.worst_constraint, None);
}

#[test]
#[should_panic(expected = "objective panicked on purpose")]
fn callback_panic_is_resumed_in_the_caller() {
    let mut problem = LogBarrier::new(Some(3));
    let _ = solve(&mut problem, &IpoptSettings::default());
}

#[test]
fn solving_works_after_a_callback_panicked() {
    let result = std::panic::catch_unwind(|| {
        let mut problem = LogBarrier::new(Some(1));
        let _ = solve(&mut problem, &IpoptSettings::default());
    });
    assert!(result.is_err());
    let solution = solve(&mut Hs071::new(), &IpoptSettings::default()).expect("IPOPT runs");
    assert_eq!(solution.status, SolveStatus::Solved);
}

#[test]
fn option_parse_cases() {
    let parse = |text| IpoptOption::parse(text).expect(text);
    assert_eq!(
        parse("max_iter=100"),
        option("max_iter", OptionValue::Int(100))
    );
    assert_eq!(parse("tol=1e-6"), option("tol", OptionValue::Num(1e-6)));
    assert_eq!(
        parse("bound_push=0.5"),
        option("bound_push", OptionValue::Num(0.5))
    );
    assert_eq!(
        parse("acceptable_tol=1"),
        option("acceptable_tol", OptionValue::Int(1))
    );
    assert_eq!(
        parse("mu_strategy=adaptive"),
        option("mu_strategy", OptionValue::Str("adaptive".into()))
    );
    assert_eq!(
        parse(" print_level = 5 "),
        option("print_level", OptionValue::Int(5))
    );
    assert_eq!(
        parse("output_file=a=b.txt"),
        option("output_file", OptionValue::Str("a=b.txt".into()))
    );
    // Not finite, so not a number.
    assert_eq!(parse("x=nan"), option("x", OptionValue::Str("nan".into())));
    // Beyond i32: a number.
    assert_eq!(parse("x=3000000000"), option("x", OptionValue::Num(3e9)));
    assert_eq!(
        "tol=1e-6".parse::<IpoptOption>(),
        Ok(option("tol", OptionValue::Num(1e-6)))
    );

    for bad in ["tol", "=5", " =5", "tol=", ""] {
        let err = IpoptOption::parse(bad).expect_err(bad);
        assert!(
            matches!(&err, IpoptError::MalformedOption { text, .. } if text == bad),
            "{err:?}"
        );
        assert!(err.to_string().contains(&format!("`{bad}`")), "{err}");
    }
}

#[test]
fn settings_defaults_and_validation() {
    let defaults = IpoptSettings::default();
    assert_eq!(defaults.ipopt_tol, 1e-8);
    assert_eq!(defaults.ipopt_max_iter, 3000);
    assert_eq!(defaults.ipopt_print_level, 0);
    assert_eq!(defaults.ipopt_max_cpu_time, None);
    assert!(defaults.ipopt_options.is_empty());
    assert_eq!(defaults.validate(), Ok(()));

    let bad = [
        IpoptSettings {
            ipopt_tol: 0.0,
            ..IpoptSettings::default()
        },
        IpoptSettings {
            ipopt_print_level: 13,
            ..IpoptSettings::default()
        },
        IpoptSettings {
            ipopt_max_cpu_time: Some(-1.0),
            ..IpoptSettings::default()
        },
        IpoptSettings {
            ipopt_max_iter: usize::MAX,
            ..IpoptSettings::default()
        },
    ];
    for settings in bad {
        assert!(matches!(
            settings.validate(),
            Err(IpoptError::InvalidSetting { .. })
        ));
        let err = solve(&mut Hs071::new(), &settings).expect_err("invalid settings");
        assert!(matches!(err, IpoptError::InvalidSetting { .. }));
    }
}

#[test]
fn status_strings() {
    assert_eq!(SolveStatus::Solved.as_str(), "solved");
    assert_eq!(SolveStatus::Infeasible.as_str(), "infeasible");
    assert_eq!(SolveStatus::IterationLimit.as_str(), "iteration_limit");
    assert_eq!(SolveStatus::Error.as_str(), "error");
}

/// Set in the child process of [`default_solve_prints_nothing`]: `quiet`
/// for a default solve, `banner` for one with `sb=no`.
const CHILD_MODE: &str = "VOLLEY_IPOPT_CHILD_MODE";
const CHILD_MARK: &str = "ipopt child solved";

/// Does nothing unless run as the child of [`default_solve_prints_nothing`].
#[test]
fn ipopt_stdout_child() {
    let mut settings = IpoptSettings::default();
    match env::var(CHILD_MODE).as_deref() {
        Ok("quiet") => {}
        Ok("banner") => settings
            .ipopt_options
            .push(option("sb", OptionValue::Str("no".into()))),
        _ => return,
    }
    let solution = solve(&mut Hs071::new(), &settings).expect("IPOPT runs");
    assert_eq!(solution.status, SolveStatus::Solved);
    println!("{CHILD_MARK}");
}

/// Runs [`ipopt_stdout_child`] in `mode`; returns the lines of its standard
/// output that are not libtest's or the child's own.
fn child_stdout_foreign_lines(mode: &str) -> Vec<String> {
    let exe = env::current_exe().expect("test binary path");
    let output = Command::new(exe)
        .args([
            "ipopt_stdout_child",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_MODE, mode)
        .output()
        .expect("child runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "child failed:\n{stdout}");
    assert!(
        stdout.contains(CHILD_MARK),
        "child did not solve:\n{stdout}"
    );
    stdout
        .replace(CHILD_MARK, "")
        .lines()
        .map(str::trim)
        .filter(|line| {
            !(line.is_empty()
                || *line == "ok"
                || line.starts_with("running ")
                || line.starts_with("test ipopt_stdout_child")
                || line.starts_with("test result:"))
        })
        .map(str::to_owned)
        .collect()
}

/// IPOPT prints with C stdio, which libtest cannot capture: run a default
/// solve in a child process and check its standard output holds nothing but
/// libtest's own lines (no banner, no iteration log). The same solve with
/// `sb=no` shows that the check would see IPOPT's banner.
#[test]
fn default_solve_prints_nothing() {
    let quiet = child_stdout_foreign_lines("quiet");
    assert!(quiet.is_empty(), "IPOPT printed:\n{}", quiet.join("\n"));
    let banner = child_stdout_foreign_lines("banner");
    assert!(
        banner.iter().any(|line| line.contains("Ipopt")),
        "no banner with sb=no: {banner:?}"
    );
}

/// The KKT solver: Volley's by default (IPOPT's log names it `ma27`, the
/// interface it is served through), MUMPS by the typed setting or by an
/// `ipopt_options` entry, which overrides the setting; both reach HS071's
/// optimum.
#[test]
fn the_linear_solver_is_chosen_by_setting_or_option() {
    use trajopt::LinearSolver;
    let cases = [
        (LinearSolver::Multifrontal, None, "ma27"),
        (LinearSolver::Mumps, None, "mumps"),
        (LinearSolver::Multifrontal, Some("mumps"), "mumps"),
        (LinearSolver::Mumps, Some("ma27"), "ma27"),
    ];
    for (setting, option_value, logged) in cases {
        let log = env::temp_dir().join(format!(
            "volley_ipopt_solver_{}_{logged}_{setting:?}.txt",
            std::process::id()
        ));
        let mut options = vec![
            option("output_file", OptionValue::Str(log.display().to_string())),
            option("file_print_level", OptionValue::Int(5)),
        ];
        if let Some(v) = option_value {
            options.push(option("linear_solver", OptionValue::Str(v.to_owned())));
        }
        let settings = IpoptSettings {
            ipopt_linear_solver: setting,
            ipopt_options: options,
            ..IpoptSettings::default()
        };
        let expected = if logged == "ma27" {
            LinearSolver::Multifrontal
        } else {
            LinearSolver::Mumps
        };
        assert_eq!(settings.linear_solver(), Some(expected));
        let solution = solve(&mut Hs071::new(), &settings).expect("IPOPT runs");
        let report = fs::read_to_string(&log).expect("IPOPT wrote its output file");
        let _ = fs::remove_file(&log);
        assert!(
            report.contains(&format!("running with linear solver {logged}.")),
            "{setting:?} / {option_value:?}: {}",
            report
                .lines()
                .find(|l| l.contains("linear solver"))
                .unwrap_or("")
        );
        assert_eq!(solution.status, SolveStatus::Solved);
        assert!((solution.objective - HS071_F).abs() < 1e-6);
    }
    // Another solver's name goes to IPOPT as given.
    let other = IpoptSettings {
        ipopt_options: vec![option("linear_solver", OptionValue::Str("ma57".into()))],
        ..IpoptSettings::default()
    };
    assert_eq!(other.linear_solver(), None);
}
