mod common;
use sequencer::*;

#[test]
fn explore() {
    let t = common::task(&[(-1.0, 0.4)], &[[-1.0, 1.1, 0.0, 0.0]], &[(-0.6, 1.0)], 0.1, 1.8);
    let set = SequencerSettings { slot: 0.3, max_slots: 8, impact_gap: 0.3, max_impacts: 4, max_impacts_per_ball: 3, candidates: 3, time_limit: 60.0, keep_apart: false, ..Default::default() };
    println!("{:?}", grid(&t, &set).unwrap());
    let g = grid(&t, &set).unwrap().unwrap();
    for s in 1..g.times.len()-1 {
        for e in s+1..g.times.len() {
            let c = Choice { impacts: vec![SlotImpact{slot:s,quad:0,ball:0}], end: e };
            println!("hit {s} end {e}: {:?}", choice_cost(&t, &set, &c).unwrap());
        }
    }
    let (c, _r) = GraphSearch.run(&t, &set).unwrap();
    println!("graph {}", c.len());
}
