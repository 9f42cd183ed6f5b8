mod common;
use sequencer::*;

#[test]
fn explore() {
    for (name, t, mi) in [("1x1", common::single_ball(), 8), ("2x2", common::two_by_two(), 8), ("3x3", common::rotation(), 12)] {
        let mut s = SequencerSettings::default();
        s.max_impacts = mi; s.max_impacts_per_ball = mi;
        let (c, r) = GraphSearch.run(&t, &s).unwrap();
        println!("{name} graph: {r:?}");
        for c in &c { println!("  {:.3} {:?} T={}", c.abstract_cost, c.sequence.iter().map(|m| (m.quad, m.ball, m.knot)).collect::<Vec<_>>(), c.guess.final_time); }
        println!("  milp binaries {}", Milp::binaries(&t, &s).unwrap());
        if name == "1x1" {
            let mut s2 = s.clone(); s2.time_limit = 10.0; s2.candidates = 3;
            let (c, r) = Milp.run(&t, &s2, &c).unwrap();
            println!("  milp {:?}", r.solves.iter().map(|s| (s.seconds, s.objective, s.bound)).collect::<Vec<_>>());
            for c in &c { println!("  {:.3} {:?} T={}", c.abstract_cost, c.sequence.iter().map(|m| (m.quad, m.ball, m.knot)).collect::<Vec<_>>(), c.guess.final_time); }
        }
    }
}
