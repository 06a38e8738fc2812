//! The policy's STOP-masked paths: the frozen agent walks episodes with STOP never taken
//! (actions sampled from the other three, at the agent's move temperature) until the step limit, and a visitor sees every step —
//! whether a STOP there would succeed, the policy's action probabilities and, on request, the
//! view embedded by f_G^I. These are the paths the agent walks while a reach head decides STOP,
//! so they serve both to diagnose STOP rules and to mine the head's hard negatives.

use std::sync::Arc;

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zsel_msgs::Action;
use zsel_node::agent::{select_action, ActionSelection, VisitFeatures};
use zsel_node::nn::categorical::probabilities;
use zsel_sim_bridge::env::{Env, EnvConfig};
use zsel_sim_bridge::task::{Episode, WorldCache};

use crate::embed::{encode_images, goal_features, ViewEncoder};
use crate::eval::{
    policy_observations, reset_all, step_unfinished, to_node_goal, EvalAgent, ReachStop,
};
use zsel_node::nn::ReachFeatures;

/// A threshold no probability reaches: STOP is never selected.
const STOP_MASKED: f32 = 2.0;

/// What the visitor sees of one step of a batch of walks (row i: episode i of the batch).
pub struct WalkStep<'a> {
    /// Step index within the episodes (0 at reset).
    pub step: usize,
    /// Row i is still walking (finished episodes keep their row, ignored).
    pub live: &'a [bool],
    /// A STOP at row i's position would succeed.
    pub success: &'a [bool],
    /// The policy's action probabilities (STOP, forward, left, right).
    pub probs: &'a [[f32; 4]],
    /// Row i's view as the reach head sees it (None without one).
    pub views: Option<&'a ReachFeatures>,
    /// Row i's goal as the reach head sees it (just the embedding `[n, E]` without a head).
    pub goals: &'a ReachFeatures,
    /// The environments (pose, world, target, camera of each row).
    pub envs: &'a [Env],
}

/// How a walk's visitor sees views: embedded by `view` alone, or as `reach`'s head sees them.
#[derive(Clone, Copy)]
pub enum WalkViews<'a> {
    /// Not at all.
    None,
    /// Embedded by this encoder.
    Embedded(ViewEncoder<'a>),
    /// As this head sees them (with maps where it compares maps).
    Reach(ReachStop<'a>),
}

/// Walks `episodes` (all at once, as one batch) with `agent`, STOP masked, environment i seeded
/// `env_seed + i` and actions sampled from `action_seed`; calls `visit` at every step.
#[allow(clippy::too_many_arguments)]
pub fn walk_masked(
    agent: &EvalAgent<'_>,
    views: WalkViews<'_>,
    episodes: &[Episode],
    config: EnvConfig,
    worlds: Arc<WorldCache>,
    env_seed: u64,
    action_seed: u64,
    visit: &mut dyn FnMut(&WalkStep<'_>) -> Result<()>,
) -> Result<()> {
    let dev = Device::Cpu;
    let res = config.camera.width;
    let len = res * res * 3;
    let n = episodes.len();
    let mut envs: Vec<Env> = (0..n)
        .map(|i| Env::new(config, worlds.clone(), env_seed + i as u64))
        .collect::<Result<_>>()?;
    let mut obs = vec![0u8; n * len];
    let goal_inputs: Vec<Tensor> = reset_all(&mut envs, &mut obs, episodes)?
        .iter()
        .map(|g| agent.goal_encoder.prepare(&to_node_goal(g)?))
        .collect::<Result<_>>()?;
    let goals = match views {
        WalkViews::Reach(r) => r.goal_features(agent.goal_encoder, &goal_inputs)?,
        _ => goal_features(agent.goal_encoder, &goal_inputs, None)?,
    };
    let mut hidden = agent.policy.zero_state(n, &dev)?;
    let mut rng = StdRng::seed_from_u64(action_seed);
    let (mut prev, mut masks) = (vec![0u32; n], vec![0f32; n]);
    let mut live = vec![true; n];
    let mut visits = vec![VisitFeatures::default(); n];
    let e = agent.observation.embedding_size();
    let mut step = 0;
    while live.iter().any(|l| *l) {
        let o = encode_images(&|x| agent.observation.forward(x), &obs, n, res, 32, &dev)?;
        let o = policy_observations(agent.policy, o, e, &mut visits, &prev, &masks)?;
        let out = agent.policy.forward_step(
            &o,
            &goals.embedding,
            &Tensor::from_slice(&prev, n, &dev)?,
            &Tensor::from_slice(&masks, n, &dev)?,
            &hidden,
        )?;
        hidden = out.hidden.detach();
        let probs: Vec<[f32; 4]> = probabilities(&out.logits)?
            .to_vec2::<f32>()?
            .iter()
            .map(|p| p[..].try_into().context("four actions"))
            .collect::<Result<_>>()?;
        let views = match views {
            WalkViews::None => None,
            WalkViews::Embedded(v) => Some(ReachFeatures::embeddings(
                v.embed_frames(&obs, n, res, &dev)?,
            )),
            WalkViews::Reach(r) => Some(r.view_features(&obs, n, res, &dev)?),
        };
        let success: Vec<bool> = envs
            .iter()
            .map(|env| {
                let here = env.pose().context("pose")?.position;
                Ok(env
                    .target()
                    .zip(env.world())
                    .is_some_and(|(t, w)| t.reached(w, here)))
            })
            .collect::<Result<_>>()?;
        visit(&WalkStep {
            step,
            live: &live,
            success: &success,
            probs: &probs,
            views: views.as_ref(),
            goals: &goals,
            envs: &envs,
        })?;
        let actions: Vec<Action> = (0..n)
            .map(|i| match live[i] {
                true => {
                    Action::ALL[select_action(
                        &probs[i],
                        ActionSelection::Sample { seed: 0 },
                        Some(STOP_MASKED),
                        agent.move_temperature,
                        rng.random(),
                    )]
                }
                false => Action::Stop,
            })
            .collect();
        let mut done: Vec<bool> = live.iter().map(|l| !l).collect();
        step_unfinished(&mut envs, &mut obs, &actions, &mut done)?;
        live = done.iter().map(|d| !d).collect();
        prev = actions.iter().map(|a| a.id() as u32).collect();
        masks = vec![1.0; n];
        step += 1;
    }
    Ok(())
}
