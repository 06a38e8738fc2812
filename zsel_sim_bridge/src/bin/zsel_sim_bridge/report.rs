//! Per-episode lines as episodes finish, and the aggregate table (success, SPL, SoftSPL per
//! task and modality) at the end; optionally the same as JSON.

use serde::Serialize;
use std::collections::BTreeMap;
use zsel_msgs::EpisodeResult;

/// One finished (or aborted) episode with the run's timing.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRecord {
    pub index: u32,
    pub episode_id: String,
    pub task: String,
    pub modality: String,
    pub goal: String,
    pub success: bool,
    pub spl: f32,
    pub soft_spl: f32,
    pub steps: u32,
    pub path_length: f32,
    pub distance_to_goal: f32,
    pub stopped: bool,
    pub collisions: u32,
    /// Why it ended early (empty if it ran to STOP or the step limit).
    pub aborted: String,
    /// Frames published / answered; frames resent in lockstep.
    pub frames: u32,
    pub actions: u32,
    pub resent: u32,
    /// Frame → action time, milliseconds (mean over the episode).
    pub mean_action_ms: f64,
}

impl EpisodeRecord {
    /// The record of an EpisodeResult plus timing.
    pub fn new(
        r: &EpisodeResult,
        frames: u32,
        actions: u32,
        resent: u32,
        mean_action_ms: f64,
    ) -> EpisodeRecord {
        EpisodeRecord {
            index: r.index,
            episode_id: r.episode_id.clone(),
            task: r.task.clone(),
            modality: r.goal_modality.clone(),
            goal: r.goal.clone(),
            success: r.success,
            spl: r.spl,
            soft_spl: r.soft_spl,
            steps: r.steps,
            path_length: r.path_length,
            distance_to_goal: r.distance_to_goal,
            stopped: r.stopped,
            collisions: r.collisions,
            aborted: r.message.clone(),
            frames,
            actions,
            resent,
            mean_action_ms,
        }
    }

    /// The line printed when the episode ends.
    pub fn line(&self, total: usize) -> String {
        let outcome = if !self.aborted.is_empty() {
            format!("ABORTED ({})", self.aborted)
        } else if self.success {
            "SUCCESS".to_string()
        } else if self.stopped {
            "FAIL (stopped away from the goal)".to_string()
        } else {
            "FAIL (step limit)".to_string()
        };
        format!(
            "episode {}/{total} {} {} goal {:?}: {outcome}  spl {:.3} softspl {:.3} steps {} path {:.2} m \
             dist {:.2} m collisions {}  frames {} actions {} resent {} action {:.1} ms",
            self.index + 1,
            self.episode_id,
            self.modality,
            self.goal,
            self.spl,
            self.soft_spl,
            self.steps,
            self.path_length,
            self.distance_to_goal,
            self.collisions,
            self.frames,
            self.actions,
            self.resent,
            self.mean_action_ms
        )
    }
}

/// Means over a group of episodes.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Aggregate {
    pub task: String,
    pub modality: String,
    pub episodes: usize,
    pub aborted: usize,
    pub success: f64,
    pub spl: f64,
    pub soft_spl: f64,
    pub mean_steps: f64,
}

/// Aggregates per (task, modality), in name order.
pub fn aggregate(records: &[EpisodeRecord]) -> Vec<Aggregate> {
    let mut groups: BTreeMap<(String, String), Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        groups
            .entry((r.task.clone(), r.modality.clone()))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((task, modality), rs)| {
            let n = rs.len() as f64;
            let mean = |f: &dyn Fn(&EpisodeRecord) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n;
            Aggregate {
                task,
                modality,
                episodes: rs.len(),
                aborted: rs.iter().filter(|r| !r.aborted.is_empty()).count(),
                success: mean(&|r| r.success as u8 as f64),
                spl: mean(&|r| r.spl as f64),
                soft_spl: mean(&|r| r.soft_spl as f64),
                mean_steps: mean(&|r| r.steps as f64),
            }
        })
        .collect()
}

/// The aggregate table as printed at the end of a run.
pub fn table(rows: &[Aggregate]) -> String {
    let mut s = format!(
        "{:<10} {:<9} {:>8} {:>7} {:>8} {:>7} {:>8} {:>7}\n",
        "task", "modality", "episodes", "aborted", "success", "SPL", "SoftSPL", "steps"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<10} {:<9} {:>8} {:>7} {:>8.3} {:>7.3} {:>8.3} {:>7.1}\n",
            r.task, r.modality, r.episodes, r.aborted, r.success, r.spl, r.soft_spl, r.mean_steps
        ));
    }
    s
}

/// Everything a run produced, as `--results FILE.json` writes it.
#[derive(Serialize)]
pub struct RunReport<'a> {
    pub episodes: &'a [EpisodeRecord],
    pub aggregate: Vec<Aggregate>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(task: &str, success: bool, spl: f32, aborted: &str) -> EpisodeRecord {
        let r = EpisodeResult {
            task: task.into(),
            goal_modality: "label".into(),
            success,
            spl,
            soft_spl: spl,
            steps: 10,
            message: aborted.into(),
            ..EpisodeResult::default()
        };
        EpisodeRecord::new(&r, 10, 10, 0, 5.0)
    }

    #[test]
    fn aggregates_per_task_and_modality() {
        let rows = aggregate(&[
            record("roomnav", true, 0.8, ""),
            record("roomnav", false, 0.0, "no action"),
            record("objectnav", true, 0.5, ""),
        ]);
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[0].task.as_str(), rows[0].episodes, rows[0].success),
            ("objectnav", 1, 1.0)
        );
        assert_eq!(
            (rows[1].episodes, rows[1].aborted, rows[1].success),
            (2, 1, 0.5)
        );
        assert!((rows[1].spl - 0.4).abs() < 1e-6);
        let t = table(&rows);
        assert!(
            t.contains("SPL") && t.contains("roomnav") && t.contains("0.400"),
            "{t}"
        );
        assert!(record("roomnav", false, 0.0, "no action")
            .line(3)
            .contains("ABORTED (no action)"));
    }
}
