//! How predictable the oracle's labels are without looking: runs the oracle on training ImageNav
//! episodes (8 envs × 3,000 steps, the first 50 training houses, 64×64) and prints the label
//! marginal, its entropy H(a) and the entropy given the previous action H(a | a_prev), in nats.
//! An imitation policy whose cross-entropy sits near H(a | a_prev) has learned the action prior
//! and nothing from its observation and goal.
//!
//! `cargo run --release -p zsel_train --example oracle_label_entropy`

use zsel_train::config::SceneSet;
use zsel_train::envs::TrainEnvs;
use zsel_train::pipeline::train_houses;
use zsel_train::sim_envs::SimTrainEnvs;

fn main() -> anyhow::Result<()> {
    let set = SceneSet {
        split: Some("train".into()),
        seeds: None,
        count: Some(50),
    };
    let n = 8;
    let mut envs = SimTrainEnvs::new(n, train_houses(&set, 50)?, 64, 7)?;
    // Row 4 of `pairs` is "no previous action" (episode start).
    let mut counts = [0f64; 4];
    let mut pairs = [[0f64; 4]; 5];
    let mut prev = vec![4usize; n];
    for _ in 0..3000 {
        let oracle = envs.oracle_actions()?;
        let results = envs.step(&oracle)?;
        for i in 0..n {
            let a = oracle[i].id() as usize;
            counts[a] += 1.0;
            pairs[prev[i]][a] += 1.0;
            prev[i] = if results[i].done { 4 } else { a };
        }
    }
    let total: f64 = counts.iter().sum();
    let h = |c: f64, m: f64| {
        if c > 0.0 {
            -(c / total) * (c / m).ln()
        } else {
            0.0
        }
    };
    let marginal: f64 = counts.iter().map(|c| h(*c, total)).sum();
    let conditional: f64 = pairs
        .iter()
        .map(|row| {
            let m: f64 = row.iter().sum();
            row.iter().map(|c| h(*c, m)).sum::<f64>()
        })
        .sum();
    let shares: Vec<String> = counts.iter().map(|c| format!("{:.3}", c / total)).collect();
    println!("labels (stop, forward, left, right): {}", shares.join(" "));
    println!("H(a) {marginal:.3} nats, H(a | a_prev) {conditional:.3} nats");
    Ok(())
}
