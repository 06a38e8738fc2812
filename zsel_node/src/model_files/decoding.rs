//! How a model's action distribution is turned into actions, stored with the weights. An
//! imitation-trained policy puts a few percent of probability on STOP wherever it is unsure, and
//! how sure it gets near a goal depends on how sharp the goal's embedding is: an image goal pushes
//! STOP far higher than a sketch does. So the STOP threshold is chosen per goal modality on
//! validation houses (`zsel_train calibrate-stop`) and the node and the evaluation both read it here.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use zsel_msgs::GoalModality;

/// Where the STOP decision comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StopSource {
    /// The policy's own STOP probability.
    #[default]
    Policy,
    /// The model's reach head: STOP when its probability reaches the modality's threshold
    /// (0.5 where none is set); the policy's STOP is never taken.
    ReachHead,
}

/// The threshold on the reach head's probability where a modality sets none.
pub const DEFAULT_REACH_THRESHOLD: f32 = 0.5;

/// Decoding settings that belong to the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Decoding {
    /// STOP only when its probability reaches this (None: plain greedy / sampling), for every
    /// modality not listed in `stop_threshold_by_modality`.
    pub stop_threshold: Option<f32>,
    /// Modality name → its own threshold (`null`: none for that modality), overriding
    /// `stop_threshold`.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub stop_threshold_by_modality: BTreeMap<String, Option<f32>>,
    /// Which probability the thresholds apply to, for every modality not listed in
    /// `stop_source_by_modality`.
    pub stop_source: StopSource,
    /// Modality name → its own STOP source, overriding `stop_source` (the reach head helps
    /// image goals, whose embeddings are sharp, more than the distilled ones).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub stop_source_by_modality: BTreeMap<String, StopSource>,
    /// Modality name → on how many steps in a row its reach head must reach the threshold
    /// before STOP (1 where none is set): one sure view of a look-alike is a common wrong STOP
    /// for label goals, two in a row much rarer.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub reach_steps_by_modality: BTreeMap<String, u32>,
    /// Modality name → how many MOVE_FORWARDs a STOP its reach head decides becomes before
    /// the STOP itself (0 where none is set): the image head's wrong STOPs lie mostly 1–1.5 m
    /// short of the goal, facing its way.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub reach_forward_by_modality: BTreeMap<String, u32>,
    /// Modality name → the temperature T its sampled moves are drawn at, p^(1/T) renormalised
    /// (1 where none is set; greedy selection ignores it). PPO's entropy bonus leaves the
    /// policy spread over the moves, and sampling that spread wanders: a lower T walks
    /// straighter while still breaking the loops greedy selection gets stuck in.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub move_temperature_by_modality: BTreeMap<String, f32>,
    /// Modality name → the side distance (m) from which a STOP its reach head decides first
    /// walks a last mile (`agent::last_mile_moves`): where the model's goal-offset head puts
    /// the goal at least this far to one side, a quarter turn that way and 1–3 MOVE_FORWARDs
    /// replace `reach_forward_by_modality`'s steps. The image head's wrong STOPs lie mostly
    /// 0.8–1.2 m beside the goal.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub last_mile_side_by_modality: BTreeMap<String, f32>,
    /// Modality name → the reach probability from which the goal-offset head steers
    /// (`agent::homing_move`): while the head is at least this sure but below its STOP
    /// threshold, the agent turns toward where the offset head puts the goal, or walks to it,
    /// instead of taking the policy's move. Needs `last_mile_side_by_modality` for it too.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub homing_from_by_modality: BTreeMap<String, f32>,
    /// Modality name → after how many steps without one the agent looks around again
    /// (`agent::LookAround`: eleven 30° turns on the spot, the first at the episode's start,
    /// ended early where homing takes over). Needs `homing_from_by_modality` for it too: a
    /// look is for homing to find the goal by.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub look_around_every_by_modality: BTreeMap<String, u32>,
    /// Modality name → for how many steps after the goal-offset head last put the goal
    /// somewhere homing goes on walking there (`agent::GoalMemory`: the guesses are kept and
    /// averaged in the episode's frame by dead reckoning). Needs `homing_from_by_modality`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub goal_memory_steps_by_modality: BTreeMap<String, u32>,
    /// Modality name → whether the agent STOPs where homing reaches the goal memory's goal
    /// (within half a metre by dead reckoning). Worth it only where the guesses the memory
    /// keeps are good: with a goal locator, not with the goal-offset head, whose guesses put
    /// the goal near the view whatever the truth. Needs `goal_memory_steps_by_modality`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub stop_at_memory_by_modality: BTreeMap<String, bool>,
    /// Modality name → the goal-offset head's gate probability from which its guesses count
    /// (homing, the goal memory, the last mile); below it the view is taken to tell nothing of
    /// where the goal is. The head fires near the goal facing away from the goal view too,
    /// and its guesses there are noise. Needs a gated head (`goal_offset_gated`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub offset_gate_from_by_modality: BTreeMap<String, f32>,
    /// Modality name → after how many steps within a metre of one spot the agent walks off
    /// toward where it has been least (`agent::Escape`, by dead reckoning), then gives the
    /// moves back to the policy. Needs a reach head for the modality's STOP.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub escape_after_by_modality: BTreeMap<String, u32>,
    /// Modality name → the policy's own STOP probability from which it STOPs as well as its
    /// reach head (`agent::policy_stop_or`; None: the head alone). The head sees the goal only
    /// facing the goal view, and most first arrivals face away; a policy trained with
    /// `ppo.policy_stop` may know it has arrived from its walk.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub policy_stop_from_by_modality: BTreeMap<String, f32>,
}

impl Decoding {
    /// The same threshold (or none) for every modality.
    pub fn uniform(stop_threshold: Option<f32>) -> Self {
        Decoding {
            stop_threshold,
            stop_threshold_by_modality: BTreeMap::new(),
            stop_source: StopSource::Policy,
            stop_source_by_modality: BTreeMap::new(),
            reach_steps_by_modality: BTreeMap::new(),
            reach_forward_by_modality: BTreeMap::new(),
            move_temperature_by_modality: BTreeMap::new(),
            last_mile_side_by_modality: BTreeMap::new(),
            homing_from_by_modality: BTreeMap::new(),
            look_around_every_by_modality: BTreeMap::new(),
            goal_memory_steps_by_modality: BTreeMap::new(),
            stop_at_memory_by_modality: BTreeMap::new(),
            offset_gate_from_by_modality: BTreeMap::new(),
            escape_after_by_modality: BTreeMap::new(),
            policy_stop_from_by_modality: BTreeMap::new(),
        }
    }

    /// From which of the policy's own STOP probabilities `modality`'s agent STOPs beside its
    /// reach head (None: never).
    pub fn policy_stop_from_for(&self, modality: GoalModality) -> Option<f32> {
        for_modality(&self.policy_stop_from_by_modality, modality).copied()
    }

    /// Whether `modality`'s agent STOPs where homing reaches the remembered goal.
    pub fn stop_at_memory_for(&self, modality: GoalModality) -> bool {
        for_modality(&self.stop_at_memory_by_modality, modality).is_some_and(|s| *s)
    }

    /// After how many steps on one spot `modality`'s agent escapes (None: never).
    pub fn escape_after_for(&self, modality: GoalModality) -> Option<u32> {
        for_modality(&self.escape_after_by_modality, modality).copied()
    }

    /// From which gate probability `modality`'s goal-offset guesses count (None: all count).
    pub fn offset_gate_from_for(&self, modality: GoalModality) -> Option<f32> {
        for_modality(&self.offset_gate_from_by_modality, modality).copied()
    }

    /// For how many steps `modality`'s homing remembers where the goal was put (None: none).
    pub fn goal_memory_steps_for(&self, modality: GoalModality) -> Option<u32> {
        for_modality(&self.goal_memory_steps_by_modality, modality).copied()
    }

    /// After how many steps without one `modality`'s agent looks around again (None: never).
    pub fn look_around_every_for(&self, modality: GoalModality) -> Option<u32> {
        for_modality(&self.look_around_every_by_modality, modality).copied()
    }

    /// From which reach probability `modality`'s goal-offset head steers (None: never).
    pub fn homing_from_for(&self, modality: GoalModality) -> Option<f32> {
        for_modality(&self.homing_from_by_modality, modality).copied()
    }

    /// From how far to one side (m) `modality`'s STOP walks a last mile (None: it does not).
    pub fn last_mile_side_for(&self, modality: GoalModality) -> Option<f32> {
        for_modality(&self.last_mile_side_by_modality, modality).copied()
    }

    /// The temperature `modality`'s sampled moves are drawn at.
    pub fn move_temperature_for(&self, modality: GoalModality) -> f32 {
        for_modality(&self.move_temperature_by_modality, modality).map_or(1.0, |t| *t)
    }

    /// How many MOVE_FORWARDs precede a STOP the reach head decides for `modality`.
    pub fn reach_forward_for(&self, modality: GoalModality) -> u32 {
        for_modality(&self.reach_forward_by_modality, modality).map_or(0, |n| *n)
    }

    /// On how many steps in a row the reach head must reach the threshold for `modality`.
    pub fn reach_steps_for(&self, modality: GoalModality) -> u32 {
        for_modality(&self.reach_steps_by_modality, modality).map_or(1, |n| (*n).max(1))
    }

    /// The STOP threshold goals of `modality` are decoded with.
    pub fn stop_threshold_for(&self, modality: GoalModality) -> Option<f32> {
        for_modality(&self.stop_threshold_by_modality, modality).map_or(self.stop_threshold, |t| *t)
    }

    /// Where goals of `modality` take STOP from.
    pub fn stop_source_for(&self, modality: GoalModality) -> StopSource {
        for_modality(&self.stop_source_by_modality, modality).map_or(self.stop_source, |s| *s)
    }

    /// Sets `modality`'s own STOP source.
    pub fn set_stop_source_for(&mut self, modality: GoalModality, source: StopSource) {
        self.stop_source_by_modality
            .insert(modality.name().to_string(), source);
    }

    /// Whether any modality takes STOP from the reach head.
    pub fn uses_reach_head(&self) -> bool {
        self.stop_source == StopSource::ReachHead
            || self
                .stop_source_by_modality
                .values()
                .any(|s| *s == StopSource::ReachHead)
    }

    /// The threshold on the reach head's probability for `modality` (see [`StopSource`]).
    pub fn reach_threshold_for(&self, modality: GoalModality) -> f32 {
        self.stop_threshold_for(modality)
            .unwrap_or(DEFAULT_REACH_THRESHOLD)
    }

    /// Sets `modality`'s own threshold (None: no threshold for it).
    pub fn set_stop_threshold_for(&mut self, modality: GoalModality, threshold: Option<f32>) {
        self.stop_threshold_by_modality
            .insert(modality.name().to_string(), threshold);
    }

    /// Checks modality names and that every threshold is a probability.
    pub fn check(&self) -> Result<()> {
        check_threshold(self.stop_threshold).context("decoding.stop_threshold")?;
        for (m, t) in &self.stop_threshold_by_modality {
            GoalModality::parse(m)
                .with_context(|| format!("decoding.stop_threshold_by_modality key {m:?}"))?;
            check_threshold(*t)
                .with_context(|| format!("decoding.stop_threshold_by_modality.{m}"))?;
        }
        for m in self.stop_source_by_modality.keys() {
            GoalModality::parse(m)
                .with_context(|| format!("decoding.stop_source_by_modality key {m:?}"))?;
        }
        for (m, n) in &self.reach_steps_by_modality {
            GoalModality::parse(m)
                .with_context(|| format!("decoding.reach_steps_by_modality key {m:?}"))?;
            if *n == 0 {
                bail!("decoding.reach_steps_by_modality.{m} is 0; it counts steps, 1 or more")
            }
        }
        for (m, t) in &self.move_temperature_by_modality {
            GoalModality::parse(m)
                .with_context(|| format!("decoding.move_temperature_by_modality key {m:?}"))?;
            if !(t.is_finite() && *t > 0.0) {
                bail!("decoding.move_temperature_by_modality.{m} is {t}; a temperature is above 0")
            }
        }
        for (field, modalities) in [
            (
                "reach_forward_by_modality",
                self.reach_forward_by_modality.keys().collect::<Vec<_>>(),
            ),
            (
                "last_mile_side_by_modality",
                self.last_mile_side_by_modality.keys().collect(),
            ),
            (
                "escape_after_by_modality",
                self.escape_after_by_modality.keys().collect(),
            ),
            (
                "policy_stop_from_by_modality",
                self.policy_stop_from_by_modality.keys().collect(),
            ),
        ] {
            for m in modalities {
                let modality = GoalModality::parse(m)
                    .with_context(|| format!("decoding.{field} key {m:?}"))?;
                if self.stop_source_for(modality) != StopSource::ReachHead {
                    bail!(
                        "decoding.{field}.{m} is set but {m} goals take STOP from the policy, \
                         not a reach head"
                    )
                }
            }
        }
        for (m, from) in &self.homing_from_by_modality {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("decoding.homing_from_by_modality key {m:?}"))?;
            check_threshold(Some(*from))
                .with_context(|| format!("decoding.homing_from_by_modality.{m}"))?;
            if self.last_mile_side_for(modality).is_none() {
                bail!("decoding.homing_from_by_modality.{m} is set but last_mile_side_by_modality.{m} is not")
            }
        }
        for (field, modalities) in [
            (
                "look_around_every_by_modality",
                self.look_around_every_by_modality
                    .keys()
                    .collect::<Vec<_>>(),
            ),
            (
                "goal_memory_steps_by_modality",
                self.goal_memory_steps_by_modality.keys().collect(),
            ),
        ] {
            for m in modalities {
                let modality = GoalModality::parse(m)
                    .with_context(|| format!("decoding.{field} key {m:?}"))?;
                if self.homing_from_for(modality).is_none() {
                    bail!("decoding.{field}.{m} is set but homing_from_by_modality.{m} is not")
                }
            }
        }
        for (m, on) in &self.stop_at_memory_by_modality {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("decoding.stop_at_memory_by_modality key {m:?}"))?;
            if *on && self.goal_memory_steps_for(modality).is_none() {
                bail!("decoding.stop_at_memory_by_modality.{m} is set but goal_memory_steps_by_modality.{m} is not")
            }
        }
        for (m, from) in &self.offset_gate_from_by_modality {
            check_threshold(Some(*from))
                .with_context(|| format!("decoding.offset_gate_from_by_modality.{m}"))?;
            let modality = GoalModality::parse(m)
                .with_context(|| format!("decoding.offset_gate_from_by_modality key {m:?}"))?;
            if self.last_mile_side_for(modality).is_none() {
                bail!("decoding.offset_gate_from_by_modality.{m} is set but last_mile_side_by_modality.{m} is not")
            }
        }
        for (m, from) in &self.policy_stop_from_by_modality {
            check_threshold(Some(*from))
                .with_context(|| format!("decoding.policy_stop_from_by_modality.{m}"))?;
        }
        for (m, after) in &self.escape_after_by_modality {
            if *after == 0 {
                bail!("decoding.escape_after_by_modality.{m} is 0; it counts steps, 1 or more")
            }
        }
        for (m, side) in &self.last_mile_side_by_modality {
            if !(side.is_finite() && *side > 0.0) {
                bail!("decoding.last_mile_side_by_modality.{m} is {side}; a distance is above 0 m")
            }
        }
        Ok(())
    }
}

/// The entry of `map` (keyed by modality name, any spelling `GoalModality::parse` accepts) for
/// `modality`.
pub(crate) fn for_modality<V>(map: &BTreeMap<String, V>, modality: GoalModality) -> Option<&V> {
    map.iter()
        .find(|(k, _)| GoalModality::parse(k).ok() == Some(modality))
        .map(|(_, v)| v)
}

/// A threshold must lie in [0, 1] (1 means STOP only at certainty).
pub fn check_threshold(threshold: Option<f32>) -> Result<()> {
    match threshold {
        Some(t) if !(0.0..=1.0).contains(&t) => bail!("{t} is not a probability in [0, 1]"),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policys_stop_beside_the_head_is_off_by_default_and_checked() {
        let yaml = "stop_source_by_modality:\n  image: reach_head\n";
        let head: Decoding = serde_yaml::from_str(yaml).unwrap();
        assert_eq!(head.policy_stop_from_for(GoalModality::Image), None);
        let both: Decoding = serde_yaml::from_str(&format!(
            "{yaml}policy_stop_from_by_modality:\n  image: 0.6\n"
        ))
        .unwrap();
        both.check().unwrap();
        assert_eq!(both.policy_stop_from_for(GoalModality::Image), Some(0.6));
        assert_eq!(both.policy_stop_from_for(GoalModality::Label), None);
        for (yaml, field) in [
            // Without a head the policy's STOP decides already.
            (
                "policy_stop_from_by_modality:\n  label: 0.6\n",
                "policy_stop_from_by_modality.label",
            ),
            (
                "stop_source_by_modality:\n  image: reach_head\npolicy_stop_from_by_modality:\n  image: 1.5\n",
                "policy_stop_from_by_modality.image",
            ),
        ] {
            let d: Decoding = serde_yaml::from_str(yaml).unwrap();
            let err = format!("{:#}", d.check().unwrap_err());
            assert!(err.contains(field), "{err}");
        }
    }

    #[test]
    fn reach_forward_defaults_to_none_and_needs_a_reach_head() {
        let yaml = "stop_source_by_modality:\n  image: reach_head\nreach_forward_by_modality:\n  image: 1\n";
        let d: Decoding = serde_yaml::from_str(yaml).unwrap();
        d.check().unwrap();
        assert_eq!(d.reach_forward_for(GoalModality::Image), 1);
        assert_eq!(d.reach_forward_for(GoalModality::Label), 0);
        let policy: Decoding =
            serde_yaml::from_str("reach_forward_by_modality:\n  label: 1\n").unwrap();
        let err = format!("{:#}", policy.check().unwrap_err());
        assert!(err.contains("reach_forward_by_modality.label"), "{err}");
    }

    #[test]
    fn the_last_mile_and_homing_are_off_by_default_and_checked() {
        let yaml =
            "stop_source_by_modality:\n  image: reach_head\nlast_mile_side_by_modality:\n  image: 0.5\n";
        let d: Decoding = serde_yaml::from_str(yaml).unwrap();
        d.check().unwrap();
        assert_eq!(d.last_mile_side_for(GoalModality::Image), Some(0.5));
        assert_eq!(d.last_mile_side_for(GoalModality::Label), None);
        assert_eq!(d.homing_from_for(GoalModality::Image), None);
        assert_eq!(d.look_around_every_for(GoalModality::Image), None);
        let looks: Decoding = serde_yaml::from_str(&format!(
            "{yaml}homing_from_by_modality:\n  image: 0.15\nlook_around_every_by_modality:\n  image: 50\n"
        ))
        .unwrap();
        looks.check().unwrap();
        assert_eq!(looks.look_around_every_for(GoalModality::Image), Some(50));
        assert_eq!(looks.escape_after_for(GoalModality::Image), None);
        let escapes: Decoding =
            serde_yaml::from_str(&format!("{yaml}escape_after_by_modality:\n  image: 40\n"))
                .unwrap();
        escapes.check().unwrap();
        assert_eq!(escapes.escape_after_for(GoalModality::Image), Some(40));
        for (bad, names) in [
            (
                "last_mile_side_by_modality:\n  label: 0.5\n",
                "last_mile_side_by_modality.label",
            ),
            (
                "stop_source: reach_head\nlast_mile_side_by_modality:\n  image: 0\n",
                "above 0",
            ),
            (
                "stop_source: reach_head\nlast_mile_side_by_modality:\n  smell: 1\n",
                "smell",
            ),
            (
                "stop_source: reach_head\nhoming_from_by_modality:\n  image: 0.3\n",
                "last_mile_side_by_modality.image is not",
            ),
            (
                "stop_source: reach_head\nlast_mile_side_by_modality:\n  image: 0.5\nhoming_from_by_modality:\n  image: 1.5\n",
                "homing_from_by_modality.image",
            ),
            (
                "stop_source: reach_head\nlast_mile_side_by_modality:\n  image: 0.5\nlook_around_every_by_modality:\n  image: 50\n",
                "look_around_every_by_modality.image is set but homing_from_by_modality.image is not",
            ),
            (
                "stop_source: reach_head\nlast_mile_side_by_modality:\n  image: 0.5\ngoal_memory_steps_by_modality:\n  image: 20\n",
                "goal_memory_steps_by_modality.image is set but homing_from_by_modality.image is not",
            ),
            (
                "escape_after_by_modality:\n  image: 40\n",
                "escape_after_by_modality.image is set but image goals take STOP from the policy",
            ),
            (
                "stop_source: reach_head\nescape_after_by_modality:\n  image: 0\n",
                "escape_after_by_modality.image is 0",
            ),
        ] {
            let d: Decoding = serde_yaml::from_str(bad).unwrap();
            let e = format!("{:#}", d.check().unwrap_err());
            assert!(e.contains(names), "{bad}: {e}");
        }
    }

    #[test]
    fn move_temperatures_default_to_one_and_must_be_positive() {
        let d: Decoding =
            serde_yaml::from_str("move_temperature_by_modality:\n  image: 0.5\n").unwrap();
        d.check().unwrap();
        assert_eq!(d.move_temperature_for(GoalModality::Image), 0.5);
        assert_eq!(d.move_temperature_for(GoalModality::Label), 1.0);
        for bad in ["image: 0", "image: -1", "image: .nan", "smell: 0.5"] {
            let d: Decoding =
                serde_yaml::from_str(&format!("move_temperature_by_modality:\n  {bad}\n")).unwrap();
            let e = format!("{:#}", d.check().unwrap_err());
            assert!(e.contains("move_temperature_by_modality"), "{bad}: {e}");
        }
    }

    #[test]
    fn reach_steps_default_to_one_and_zero_is_refused() {
        let d: Decoding = serde_yaml::from_str("reach_steps_by_modality:\n  label: 2\n").unwrap();
        d.check().unwrap();
        assert_eq!(d.reach_steps_for(GoalModality::Label), 2);
        assert_eq!(d.reach_steps_for(GoalModality::Image), 1);
        let zero: Decoding =
            serde_yaml::from_str("reach_steps_by_modality:\n  label: 0\n").unwrap();
        assert!(format!("{:#}", zero.check().unwrap_err()).contains("label"));
    }

    #[test]
    fn a_modality_override_wins_over_the_default_and_null_turns_it_off() {
        let text =
            "stop_threshold: 0.4\nstop_threshold_by_modality:\n  sketch: null\n  edgemap: 0.2\n";
        let d: Decoding = serde_yaml::from_str(text).unwrap();
        d.check().unwrap();
        assert_eq!(d.stop_threshold_for(GoalModality::Image), Some(0.4));
        assert_eq!(d.stop_threshold_for(GoalModality::Sketch), None);
        assert_eq!(d.stop_threshold_for(GoalModality::Edgemap), Some(0.2));
        let back: Decoding = serde_yaml::from_str(&serde_yaml::to_string(&d).unwrap()).unwrap();
        assert_eq!(back, d);
    }

    #[test]
    fn an_old_manifest_without_overrides_reads_as_uniform() {
        let d: Decoding = serde_yaml::from_str("stop_threshold: null\n").unwrap();
        assert_eq!(d, Decoding::uniform(None));
        assert!(!serde_yaml::to_string(&d).unwrap().contains("by_modality"));
        assert_eq!(d.stop_source, StopSource::Policy);
    }

    #[test]
    fn the_reach_head_source_reads_back_and_defaults_its_threshold() {
        let text = "stop_source: reach_head\nstop_threshold_by_modality:\n  image: 0.9\n";
        let d: Decoding = serde_yaml::from_str(text).unwrap();
        assert_eq!(d.stop_source, StopSource::ReachHead);
        assert_eq!(d.reach_threshold_for(GoalModality::Image), 0.9);
        assert_eq!(
            d.reach_threshold_for(GoalModality::Label),
            DEFAULT_REACH_THRESHOLD
        );
        assert!(serde_yaml::from_str::<Decoding>("stop_source: oracle\n").is_err());
        let mixed: Decoding =
            serde_yaml::from_str("stop_source_by_modality:\n  image: reach_head\n").unwrap();
        assert_eq!(
            mixed.stop_source_for(GoalModality::Image),
            StopSource::ReachHead
        );
        assert_eq!(
            mixed.stop_source_for(GoalModality::Audio),
            StopSource::Policy
        );
        assert!(mixed.uses_reach_head() && !d.stop_source_by_modality.contains_key("label"));
        let bad: Decoding =
            serde_yaml::from_str("stop_source_by_modality:\n  smell: policy\n").unwrap();
        assert!(format!("{:#}", bad.check().unwrap_err()).contains("stop_source_by_modality"));
    }

    #[test]
    fn bad_modalities_and_thresholds_are_named() {
        let d: Decoding =
            serde_yaml::from_str("stop_threshold_by_modality:\n  smell: 0.3\n").unwrap();
        assert!(format!("{:#}", d.check().unwrap_err()).contains("smell"));
        let d: Decoding =
            serde_yaml::from_str("stop_threshold_by_modality:\n  image: 1.5\n").unwrap();
        let e = format!("{:#}", d.check().unwrap_err());
        assert!(
            e.contains("stop_threshold_by_modality.image") && e.contains("1.5"),
            "{e}"
        );
        assert!(Decoding::uniform(Some(-0.1)).check().is_err());
    }
}
