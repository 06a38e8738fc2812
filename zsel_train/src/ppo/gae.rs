//! Generalised advantage estimation (GAE), exactly as habitat-baselines' RolloutStorage computes
//! it for the official ZER trainer: a done step (mask 0) cuts both bootstrap and trace.

/// Returns (advantages, returns), each `num_steps * num_envs`, time-major (`t * num_envs + e`).
///
/// `rewards[t*N+e]` is the reward after the action at step t; `values` holds `num_steps + 1`
/// rows (the last is the bootstrap value of the observation after the rollout); `next_masks[t*N+e]`
/// is 0 when the episode ended with the action at step t (so step t+1 starts a new one), else 1.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    next_masks: &[f32],
    num_envs: usize,
    gamma: f32,
    lambda: f32,
) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
    let n = num_envs;
    if n == 0 || !rewards.len().is_multiple_of(n) {
        anyhow::bail!(
            "gae: rewards length {} is not a multiple of num_envs {}",
            rewards.len(),
            n
        );
    }
    let t_len = rewards.len() / n;
    if values.len() != (t_len + 1) * n {
        anyhow::bail!(
            "gae: values length {} != (num_steps {} + 1) * num_envs {}",
            values.len(),
            t_len,
            n
        );
    }
    if next_masks.len() != t_len * n {
        anyhow::bail!(
            "gae: next_masks length {} != num_steps {} * num_envs {}",
            next_masks.len(),
            t_len,
            n
        );
    }
    let mut advantages = vec![0.0f32; t_len * n];
    let mut returns = vec![0.0f32; t_len * n];
    for e in 0..n {
        let mut running = 0.0f32;
        for t in (0..t_len).rev() {
            let i = t * n + e;
            let mask = next_masks[i];
            let delta = rewards[i] + gamma * values[i + n] * mask - values[i];
            running = delta + gamma * lambda * mask * running;
            advantages[i] = running;
            returns[i] = running + values[i];
        }
    }
    Ok((advantages, returns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_env_matches_hand_computation() {
        // Three steps, no episode end: deltas d_t = r_t + g v_{t+1} - v_t.
        let (g, l) = (0.9f32, 0.5f32);
        let rewards = [1.0, 0.0, 2.0];
        let values = [0.5, 1.0, -1.0, 3.0];
        let masks = [1.0, 1.0, 1.0];
        let (adv, ret) = gae(&rewards, &values, &masks, 1, g, l).unwrap();
        let d2 = 2.0 + g * 3.0 + 1.0; // − v_2, with v_2 = −1
        let d1 = 0.0 - g * 1.0 - 1.0; // g v_2, with v_2 = −1
        let d0 = 1.0 + g * 1.0 - 0.5;
        let a2 = d2;
        let a1 = d1 + g * l * a2;
        let a0 = d0 + g * l * a1;
        for (got, want) in adv.iter().zip([a0, a1, a2]) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        for (i, (r, a)) in ret.iter().zip(&adv).enumerate() {
            assert!((r - (a + values[i])).abs() < 1e-6);
        }
    }

    #[test]
    fn done_cuts_bootstrap_and_trace() {
        // Two envs; env 0 ends its episode at step 0, env 1 never does.
        let rewards = [10.0, 1.0, 5.0, 1.0];
        let values = [0.0, 0.0, 100.0, 0.0, 7.0, 7.0];
        let masks = [0.0, 1.0, 1.0, 1.0];
        let (adv, _) = gae(&rewards, &values, &masks, 2, 1.0, 1.0).unwrap();
        // Env 0, step 0: delta = 10 - 0 (no bootstrap of the 100), and no trace from step 1.
        assert!((adv[0] - 10.0).abs() < 1e-6);
        // Env 0, step 1: 5 + 7 - 100.
        assert!((adv[2] - (5.0 + 7.0 - 100.0)).abs() < 1e-6);
        // Env 1: undiscounted sum of rewards plus the bootstrap minus v_0.
        assert!((adv[1] - (1.0 + 1.0 + 7.0 - 0.0)).abs() < 1e-6);
    }

    #[test]
    fn bad_lengths_are_errors() {
        assert!(gae(&[1.0, 2.0, 3.0], &[0.0; 4], &[1.0; 3], 2, 0.99, 0.95).is_err());
        assert!(gae(&[1.0, 2.0], &[0.0; 3], &[1.0; 2], 2, 0.99, 0.95).is_err());
        assert!(gae(&[1.0, 2.0], &[0.0; 4], &[1.0; 1], 2, 0.99, 0.95).is_err());
    }
}
