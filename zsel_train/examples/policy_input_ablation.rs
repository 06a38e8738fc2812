//! Which inputs an imitation policy uses: collects oracle rollouts (β = 1, labels = executed
//! actions) on training ImageNav episodes with a model's frozen encoders, then prints the
//! policy's cross-entropy of the oracle labels with all inputs, with the observation embedding
//! zeroed, and with the goal embedding zeroed. Equal numbers mean the input is ignored.
//!
//! `cargo run --release -p zsel_train --example policy_input_ablation -- MODEL_DIR [ROLLOUTS]`

use anyhow::{Context, Result};
use candle_core::{Device, Tensor, D};
use rand::SeedableRng;
use zsel_msgs::GoalModality;
use zsel_node::model_files::Model;
use zsel_node::nn::{frozen_var_builder, Kernels, VisualEncoder};
use zsel_train::collect::{Acting, Collector, FrozenEncoders};
use zsel_train::config::SceneSet;
use zsel_train::pipeline::train_houses;
use zsel_train::ppo::update::minibatch_inputs;
use zsel_train::rollout::{RolloutShape, RolloutStorage};
use zsel_train::sim_envs::SimTrainEnvs;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .context("usage: policy_input_ablation MODEL_DIR [ROLLOUTS]")?;
    let rollouts: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(8);
    let dev = Device::Cpu;
    let model = Model::load(std::path::Path::new(dir), Kernels::Zsel, &dev)?;
    let arch = &model.manifest.architecture;
    let frozen = |vars| -> Result<VisualEncoder> {
        Ok(VisualEncoder::new(
            arch.resnet9(Kernels::Zsel),
            arch.embedding_size,
            frozen_var_builder(vars, &dev)?,
        )?)
    };
    let obs_net = frozen(&model.observation.vars)?;
    let goal_net = frozen(&model.goal_encoders[&GoalModality::Image].vars)?;
    let (fo, fg) = (
        |x: &Tensor| obs_net.forward(x),
        |x: &Tensor| goal_net.forward(x),
    );
    let enc = FrozenEncoders {
        observation: &fo,
        goal: &fg,
    };
    let set = SceneSet {
        split: Some("train".into()),
        seeds: None,
        count: Some(1000),
    };
    let n = 16;
    let envs = SimTrainEnvs::new(n, train_houses(&set, 1000)?, arch.resolution, 99)?;
    let policy = &model.policy.net;
    let pc = *policy.config();
    let shape = RolloutShape {
        num_steps: 64,
        num_envs: n,
        obs_dim: pc.embedding_size,
        goal_dim: pc.embedding_size,
        hidden_layers: pc.num_layers,
        hidden_size: pc.hidden_size,
    };
    let mut col = Collector::new(
        envs,
        &enc,
        pc.embedding_size,
        pc.num_layers,
        pc.hidden_size,
        5,
        50,
    )?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut sums = [0.0f64; 3];
    let mut steps = 0usize;
    for _ in 0..rollouts {
        let mut st = RolloutStorage::new(shape)?;
        col.start(&mut st)?;
        col.collect(&mut st, policy, &enc, Acting::OracleMix { beta: 1.0 })?;
        st.compute_returns(&col.bootstrap_values(policy)?, 0.99, 0.95)?;
        let mb = st.recurrent_minibatches(1, &mut rng)?.remove(0);
        let [obs, goal, prev, masks, h0] = minibatch_inputs(&mb, &shape)?;
        let b = mb.num_steps * mb.num_envs;
        let labels = Tensor::from_slice(&mb.actions, b, &dev)?.unsqueeze(1)?;
        for (k, (o, g)) in [
            (obs.clone(), goal.clone()),
            (obs.zeros_like()?, goal.clone()),
            (obs.clone(), goal.zeros_like()?),
        ]
        .into_iter()
        .enumerate()
        {
            let out = policy.forward_sequence(&o, &g, &prev, &masks, &h0)?;
            let log_p = candle_nn::ops::log_softmax(&out.logits.reshape((b, ()))?, D::Minus1)?;
            let ce = log_p
                .gather(&labels, 1)?
                .sum_all()?
                .neg()?
                .to_scalar::<f32>()?;
            sums[k] += ce as f64;
        }
        steps += b;
    }
    let ce = sums.map(|s| s / steps as f64);
    println!("{steps} oracle steps; cross-entropy of the labels (nats):");
    println!("  all inputs {:.3}", ce[0]);
    println!("  observation zeroed {:.3}", ce[1]);
    println!("  goal zeroed {:.3}", ce[2]);
    Ok(())
}
