//! PPO as in the official ZER trainer (habitat-baselines PPO): GAE, the clipped objective and
//! the update loop over recurrent minibatches.

pub mod gae;
pub mod loss;
pub mod update;
