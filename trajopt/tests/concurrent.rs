//! Solves side by side in one process: 8 threads (more than the machine's
//! cores) each solving both paper tasks several times give results
//! bit-identical to the same solves run one after another, with Volley's
//! KKT solver (no shared lock) and with MUMPS (serialised by its lock).
//! These run the optimizer: use `--release`.

mod common;

use trajopt::{
    optimize, CollocationSettings, ContactMode, Impact, IpoptSettings, LinearSolver, Task,
};

/// What must be identical: status, iterations, objective and every variable.
type Fingerprint = (String, usize, u64, Vec<u64>);

fn fingerprint(task: &Task, impacts: &[Impact], ipopt: &IpoptSettings) -> Fingerprint {
    let settings = CollocationSettings {
        contact: ContactMode::Center,
        ..CollocationSettings::default()
    };
    let out = optimize(task, impacts, &settings, ipopt, None).expect("the NLP runs");
    (
        out.solution.status_name.to_owned(),
        out.solution.iterations,
        out.solution.objective.to_bits(),
        out.solution.x.iter().map(|v| v.to_bits()).collect(),
    )
}

fn stress(solver: LinearSolver, threads: usize, rounds: usize) {
    let ipopt = IpoptSettings {
        ipopt_linear_solver: solver,
        ..IpoptSettings::default()
    };
    let cases = [common::single_ball(0.05), common::two_by_two(0.05)];
    let serial: Vec<_> = cases
        .iter()
        .map(|(t, i)| fingerprint(t, i, &ipopt))
        .collect();
    for (status, _, _, _) in &serial {
        assert_eq!(status, "Solve_Succeeded");
    }
    let results: Vec<Vec<(usize, Fingerprint)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|thread| {
                let (cases, ipopt) = (&cases, &ipopt);
                s.spawn(move || {
                    (0..rounds)
                        .map(|round| {
                            let c = (thread + round) % cases.len();
                            (c, fingerprint(&cases[c].0, &cases[c].1, ipopt))
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("no thread panicked"))
            .collect()
    });
    let mut count = 0;
    for (thread, runs) in results.iter().enumerate() {
        for (c, f) in runs {
            assert_eq!(
                f, &serial[*c],
                "{solver:?}: thread {thread}, case {c} differs from its serial solve"
            );
            count += 1;
        }
    }
    assert_eq!(count, threads * rounds);
}

#[test]
fn concurrent_solves_with_volleys_kkt_solver_are_bit_identical_to_serial_ones() {
    stress(LinearSolver::Multifrontal, 8, 3);
}

#[test]
fn concurrent_solves_with_mumps_are_bit_identical_to_serial_ones() {
    stress(LinearSolver::Mumps, 8, 1);
}
