//! Evaluation tables: per task and modality (and ImageNav difficulty), per agent (the ZSEL agent,
//! the random floor, the oracle ceiling), Success and SPL as mean ± std over seeds, written as
//! Markdown for people and JSON for tools.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// Who acted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// The trained agent with the modality's goal encoder plugged in (zero-shot for non-image).
    Zsel,
    /// Uniformly random actions: the floor.
    Random,
    /// The simulator's shortest-path follower: the ceiling.
    Oracle,
}

impl AgentKind {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Zsel => "zsel",
            AgentKind::Random => "random",
            AgentKind::Oracle => "oracle",
        }
    }
}

/// Success and SPL of one evaluation seed.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// Episodes run.
    pub episodes: usize,
    /// Success rate in [0, 1].
    pub success: f64,
    /// Mean SPL in [0, 1].
    pub spl: f64,
}

/// One row of the table: a task/modality/difficulty cell for one agent, over several seeds.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ResultRow {
    /// `imagenav`, `objectnav`, `roomnav`, `viewnav`.
    pub task: String,
    /// Goal modality name.
    pub modality: String,
    /// `easy` / `medium` / `hard` / `all` for ImageNav, `all` otherwise.
    pub difficulty: String,
    /// Who acted.
    pub agent: AgentKind,
    /// Mean success over seeds, in [0, 1].
    pub success: f64,
    /// Standard deviation of success over seeds.
    pub success_std: f64,
    /// Mean SPL over seeds, in [0, 1].
    pub spl: f64,
    /// Standard deviation of SPL over seeds.
    pub spl_std: f64,
    /// Episodes per seed.
    pub episodes: usize,
    /// Seeds evaluated.
    pub seeds: Vec<u64>,
    /// The per-seed numbers.
    pub per_seed: Vec<SeedResult>,
}

impl ResultRow {
    /// Aggregates per-seed results into a row.
    pub fn from_seeds(
        task: &str,
        modality: &str,
        difficulty: &str,
        agent: AgentKind,
        per_seed: Vec<SeedResult>,
    ) -> Self {
        let (success, success_std) = mean_std(per_seed.iter().map(|s| s.success));
        let (spl, spl_std) = mean_std(per_seed.iter().map(|s| s.spl));
        ResultRow {
            task: task.to_string(),
            modality: modality.to_string(),
            difficulty: difficulty.to_string(),
            agent,
            success,
            success_std,
            spl,
            spl_std,
            episodes: per_seed.first().map(|s| s.episodes).unwrap_or(0),
            seeds: per_seed.iter().map(|s| s.seed).collect(),
            per_seed,
        }
    }
}

/// The whole evaluation: what was evaluated, on what, with which weights.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalReport {
    /// Scenes evaluated (split name or seed range, as given).
    pub scenes: String,
    /// The weights used (model folder).
    pub weights: String,
    /// How actions were chosen from the policy.
    #[serde(default)]
    pub decoding: String,
    /// The rows.
    pub rows: Vec<ResultRow>,
}

/// Mean and population standard deviation; (NaN, NaN) for no values.
pub fn mean_std(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = values.collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    (mean, var.sqrt())
}

impl EvalReport {
    /// The table as Markdown: one line per task/modality/difficulty, agents side by side.
    pub fn to_markdown(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "Scenes: {} · weights: {} · actions: {}\n\n",
            self.scenes, self.weights, self.decoding
        ));
        out.push_str("Success and SPL in %, mean ± std over seeds.\n\n");
        out.push_str("| task | modality | difficulty | ZSEL success | ZSEL SPL | random success | random SPL | oracle success | oracle SPL | episodes × seeds |\n");
        out.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
        let mut keys: Vec<(String, String, String)> = Vec::new();
        for r in &self.rows {
            let k = (r.task.clone(), r.modality.clone(), r.difficulty.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        for (task, modality, diff) in keys {
            let cell = |agent: AgentKind| {
                self.rows.iter().find(|r| {
                    r.task == task
                        && r.modality == modality
                        && r.difficulty == diff
                        && r.agent == agent
                })
            };
            let fmt = |r: Option<&ResultRow>, spl: bool| match r {
                Some(r) if spl => format!("{:.1} ± {:.1}", 100.0 * r.spl, 100.0 * r.spl_std),
                Some(r) => format!("{:.1} ± {:.1}", 100.0 * r.success, 100.0 * r.success_std),
                None => "–".to_string(),
            };
            let any = cell(AgentKind::Zsel)
                .or(cell(AgentKind::Random))
                .or(cell(AgentKind::Oracle));
            let size = any
                .map(|r| format!("{} × {}", r.episodes, r.seeds.len()))
                .unwrap_or_default();
            out.push_str(&format!(
                "| {task} | {modality} | {diff} | {} | {} | {} | {} | {} | {} | {size} |\n",
                fmt(cell(AgentKind::Zsel), false),
                fmt(cell(AgentKind::Zsel), true),
                fmt(cell(AgentKind::Random), false),
                fmt(cell(AgentKind::Random), true),
                fmt(cell(AgentKind::Oracle), false),
                fmt(cell(AgentKind::Oracle), true),
            ));
        }
        out
    }

    /// Writes `<stem>.md` and `<stem>.json` and returns their paths.
    pub fn write(&self, stem: &Path) -> Result<(PathBuf, PathBuf)> {
        if let Some(dir) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let (md, json) = (with_suffix(stem, ".md"), with_suffix(stem, ".json"));
        std::fs::write(&md, self.to_markdown())
            .with_context(|| format!("writing {}", md.display()))?;
        std::fs::write(&json, serde_json::to_string_pretty(self)?)
            .with_context(|| format!("writing {}", json.display()))?;
        Ok((md, json))
    }
}

/// `stem` with `suffix` appended (not `with_extension`, which would eat a dotted stem such as
/// `results_t0.3`).
pub fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seeds(vals: &[(f64, f64)]) -> Vec<SeedResult> {
        vals.iter()
            .enumerate()
            .map(|(i, (s, p))| SeedResult {
                seed: i as u64,
                episodes: 10,
                success: *s,
                spl: *p,
            })
            .collect()
    }

    #[test]
    fn mean_and_std_over_seeds() {
        let row = ResultRow::from_seeds(
            "imagenav",
            "image",
            "easy",
            AgentKind::Zsel,
            seeds(&[(0.2, 0.1), (0.4, 0.3), (0.6, 0.2)]),
        );
        assert!((row.success - 0.4).abs() < 1e-12);
        assert!((row.success_std - (0.08f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((row.spl - 0.2).abs() < 1e-12);
        assert_eq!(row.seeds, vec![0, 1, 2]);
        assert_eq!(row.episodes, 10);
    }

    #[test]
    fn markdown_puts_agents_side_by_side_and_json_round_trips() {
        let report = EvalReport {
            scenes: "test".into(),
            weights: "models/zsel-default".into(),
            decoding: "greedy".into(),
            rows: vec![
                ResultRow::from_seeds(
                    "objectnav",
                    "label",
                    "all",
                    AgentKind::Zsel,
                    seeds(&[(0.5, 0.25)]),
                ),
                ResultRow::from_seeds(
                    "objectnav",
                    "label",
                    "all",
                    AgentKind::Random,
                    seeds(&[(0.1, 0.05)]),
                ),
            ],
        };
        let md = report.to_markdown();
        let line = md.lines().find(|l| l.starts_with("| objectnav")).unwrap();
        assert!(
            line.contains("50.0 ± 0.0") && line.contains("10.0 ± 0.0") && line.contains("–"),
            "{line}"
        );
        let back: EvalReport =
            serde_json::from_str(&serde_json::to_string(&report).unwrap()).unwrap();
        assert_eq!(back, report);
    }

    #[test]
    fn dotted_stems_keep_their_dots() {
        assert_eq!(
            with_suffix(Path::new("out/results_t0.3"), ".md"),
            PathBuf::from("out/results_t0.3.md")
        );
    }
}
