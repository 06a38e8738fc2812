//! What the trainer needs from a batch of navigation environments, as one narrow trait: the
//! simulator's vectorized environments implement it (sim_envs.rs), and so does a tiny toy task
//! used by the tests, so the training loops are tested without the simulator.

use anyhow::Result;
use zsel_msgs::Action;

/// How an episode ended, reported on the step that ended it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeEnd {
    /// Task success (ImageNav: STOP within 1 m).
    pub success: bool,
    /// Success weighted by path length.
    pub spl: f32,
    /// Soft SPL (progress-weighted).
    pub soft_spl: f32,
    /// Steps taken.
    pub steps: u32,
    /// Geodesic distance to the goal at the end (m).
    pub distance_to_goal: f32,
}

/// The result of one step of one environment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// Reward of the step (the view reward during training).
    pub reward: f32,
    /// Whether the episode ended with this step (the env has already reset).
    pub done: bool,
    /// Metrics of the ended episode when `done`.
    pub end: Option<EpisodeEnd>,
}

/// N environments stepped together; ended episodes reset automatically.
pub trait TrainEnvs {
    /// Number of environments.
    fn num_envs(&self) -> usize;

    /// Side of the square RGB observations and goal images.
    fn resolution(&self) -> usize;

    /// Current observations, `num_envs × R × R × 3` RGB bytes (HWC).
    fn observations(&self) -> &[u8];

    /// Goal images of the current episodes, `num_envs × R × R × 3` RGB bytes (HWC).
    fn goal_images(&self) -> &[u8];

    /// The oracle's best next action in every environment.
    fn oracle_actions(&mut self) -> Result<Vec<Action>>;

    /// Steps every environment with its action.
    fn step(&mut self, actions: &[Action]) -> Result<Vec<StepResult>>;
}

#[cfg(test)]
pub mod toy {
    //! A toy task for the training-loop tests: the observation is one of four fixed noise
    //! patterns, each naming the oracle action; acting as the oracle earns +1, anything else 0.
    use super::*;

    /// The toy environments.
    pub struct ToyEnvs {
        n: usize,
        res: usize,
        patterns: Vec<Vec<u8>>,
        state: Vec<usize>,
        t: Vec<u32>,
        hits: Vec<u32>,
        obs: Vec<u8>,
        goals: Vec<u8>,
        rng: u64,
        episode_len: u32,
    }

    impl ToyEnvs {
        /// `n` envs with `res`×`res` observations and episodes of `episode_len` steps.
        pub fn new(n: usize, res: usize, episode_len: u32, seed: u64) -> Self {
            let mut rng = seed | 1;
            let mut next = move || {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                rng
            };
            let patterns = (0..4)
                .map(|_| (0..res * res * 3).map(|_| (next() % 256) as u8).collect())
                .collect();
            let mut envs = ToyEnvs {
                n,
                res,
                patterns,
                state: vec![0; n],
                t: vec![0; n],
                hits: vec![0; n],
                obs: vec![0; n * res * res * 3],
                goals: vec![128; n * res * res * 3],
                rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
                episode_len,
            };
            for e in 0..n {
                envs.redraw(e);
            }
            envs
        }

        fn redraw(&mut self, e: usize) {
            self.rng ^= self.rng << 13;
            self.rng ^= self.rng >> 7;
            self.rng ^= self.rng << 17;
            self.state[e] = (self.rng % 4) as usize;
            let len = self.res * self.res * 3;
            self.obs[e * len..(e + 1) * len].copy_from_slice(&self.patterns[self.state[e]]);
        }
    }

    impl TrainEnvs for ToyEnvs {
        fn num_envs(&self) -> usize {
            self.n
        }
        fn resolution(&self) -> usize {
            self.res
        }
        fn observations(&self) -> &[u8] {
            &self.obs
        }
        fn goal_images(&self) -> &[u8] {
            &self.goals
        }
        fn oracle_actions(&mut self) -> Result<Vec<Action>> {
            Ok(self.state.iter().map(|s| Action::ALL[*s]).collect())
        }
        fn step(&mut self, actions: &[Action]) -> Result<Vec<StepResult>> {
            let mut out = Vec::with_capacity(self.n);
            for (e, a) in actions.iter().enumerate() {
                let hit = a.id() as usize == self.state[e];
                self.t[e] += 1;
                self.hits[e] += hit as u32;
                let done = self.t[e] >= self.episode_len;
                let end = done.then(|| EpisodeEnd {
                    success: self.hits[e] == self.episode_len,
                    spl: self.hits[e] as f32 / self.episode_len as f32,
                    soft_spl: 0.0,
                    steps: self.t[e],
                    distance_to_goal: 0.0,
                });
                if done {
                    self.t[e] = 0;
                    self.hits[e] = 0;
                }
                self.redraw(e);
                out.push(StepResult {
                    reward: hit as u32 as f32,
                    done,
                    end,
                });
            }
            Ok(out)
        }
    }
}
