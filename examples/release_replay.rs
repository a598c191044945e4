//! Replays a random release-while-moving sequence of `myofem envelope` and prints the
//! Newton residual history of every attempt of step K:
//! `cargo run --release --example release_replay -- PRESET SEED K`
use myofem::model::{ModelConfig, Muscle};
use myofem::params::Fidelity;

use cli::drive::inputs;
use cli::stress::ReleaseInputs;

/// The binary's stress tool (this example replays its sequences).
#[allow(dead_code)]
#[path = "../src/cli"]
mod cli {
    pub mod drive;
    pub mod stress;
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let f: Fidelity = args
        .get(1)
        .map_or(Fidelity::Fast, |s| s.parse().expect("a preset"));
    let seed: u64 = args.get(2).map_or(3, |s| s.parse().expect("a seed"));
    let k: usize = args.get(3).map_or(0, |s| s.parse().expect("a step"));
    let mut m = Muscle::new(&ModelConfig::preset(f)).expect("model");
    let mut seq = ReleaseInputs::new(seed);
    m.initialize(&inputs(&m, seq.length, 0.0, 0.0))
        .expect("initial state");
    for i in 0..=k {
        let a_prev = seq.activation;
        let (t, h, u) = seq.next_step(&m);
        if i == k {
            println!(
                "step {i}: t = {t}, h = {h}, a {a_prev} → {}, L = {}, v = {}",
                u.activation, u.mtu_length, u.mtu_velocity
            );
            m.set_trace(true);
        }
        let r = m.step(t, h, &u);
        if i == k || r.is_err() {
            if let Some(tr) = m.simulation().trace.as_ref() {
                tr.iter().for_each(|l| println!("{l}"));
            }
            println!("step {i}: {r:?}");
            return;
        }
    }
}
