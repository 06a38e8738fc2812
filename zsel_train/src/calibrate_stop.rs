//! Choosing each goal modality's STOP threshold on validation houses. How sure the policy gets
//! that it has arrived depends on how sharp the goal embedding is (an image goal pushes STOP
//! far higher than a sketch), so one threshold for all modalities helps ImageNav and breaks
//! sketch goals. The sweep evaluates the frozen agent once per candidate threshold, picks per
//! modality the candidate with the best mean success over that modality's cells (SPL breaks
//! ties, then the earlier candidate), and can write the choice into the model's manifest, where
//! the node and `eval` read it.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use zsel_node::model_files::{check_threshold, Decoding, Manifest, StopSource};
use zsel_node::nn::Kernels;

use crate::cli::SceneArgs;
use crate::eval::default_cells;
use crate::pipeline::{cell_modalities, log, EvalSetup};
use crate::report::{with_suffix, AgentKind, ResultRow};

/// The ZSEL rows of one candidate threshold.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Candidate {
    /// The threshold (None: no threshold).
    pub stop_threshold: Option<f32>,
    /// One row per evaluated cell.
    pub rows: Vec<ResultRow>,
}

/// A whole sweep and what it chose.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct StopSweep {
    /// Scenes evaluated.
    pub scenes: String,
    /// The weights.
    pub weights: String,
    /// Every candidate's rows, in the order tried.
    pub candidates: Vec<Candidate>,
    /// Modality name → chosen threshold.
    pub chosen: BTreeMap<String, Option<f32>>,
    /// Which probability the thresholds apply to (`none` means 0.5 for the reach head).
    #[serde(default)]
    pub stop_source: StopSource,
}

/// Parses `--stop-source`.
pub fn parse_stop_source(text: &str) -> Result<StopSource> {
    match text {
        "policy" => Ok(StopSource::Policy),
        "reach_head" => Ok(StopSource::ReachHead),
        t => bail!("--stop-source must be policy or reach_head, got {t:?}"),
    }
}

/// Parses `none,0.2,0.3` into candidate thresholds.
pub fn parse_candidates(text: &str) -> Result<Vec<Option<f32>>> {
    let candidates: Vec<Option<f32>> = text
        .split(',')
        .map(|c| match c.trim() {
            "none" => Ok(None),
            c => {
                let t: f32 = c
                    .parse()
                    .with_context(|| format!("--thresholds: {c:?} is neither a number nor none"))?;
                check_threshold(Some(t)).with_context(|| format!("--thresholds: {c}"))?;
                Ok(Some(t))
            }
        })
        .collect::<Result<_>>()?;
    if candidates.is_empty() {
        bail!("--thresholds: no candidates")
    }
    Ok(candidates)
}

/// Per modality, the candidate with the best mean success over its cells (then SPL, then the
/// earlier candidate).
pub fn choose(candidates: &[Candidate]) -> BTreeMap<String, Option<f32>> {
    let mut best: BTreeMap<String, (f64, f64, Option<f32>)> = BTreeMap::new();
    for c in candidates {
        let mut by_modality: BTreeMap<&str, Vec<&ResultRow>> = BTreeMap::new();
        for r in c.rows.iter().filter(|r| r.agent == AgentKind::Zsel) {
            by_modality.entry(&r.modality).or_default().push(r);
        }
        for (m, rows) in by_modality {
            let n = rows.len() as f64;
            let success = rows.iter().map(|r| r.success).sum::<f64>() / n;
            let spl = rows.iter().map(|r| r.spl).sum::<f64>() / n;
            let better = match best.get(m) {
                None => true,
                Some(&(s, p, _)) => success > s || (success == s && spl > p),
            };
            if better {
                best.insert(m.to_string(), (success, spl, c.stop_threshold));
            }
        }
    }
    best.into_iter().map(|(m, (_, _, t))| (m, t)).collect()
}

impl StopSweep {
    /// Candidates as rows, cells as columns (success / SPL in %), then the choice.
    pub fn to_markdown(&self) -> String {
        let name = |t: Option<f32>| t.map_or("none".to_string(), |t| t.to_string());
        let mut out = format!(
            "STOP-threshold sweep · scenes: {} · weights: {} · STOP from: {:?} · actions sampled\n\n\
             Success / SPL in %, mean over seeds.\n\n",
            self.scenes, self.weights, self.stop_source
        );
        let Some(first) = self.candidates.first() else {
            return out;
        };
        let label = |r: &ResultRow| match r.difficulty.as_str() {
            "all" => format!("{} {}", r.task, r.modality),
            d => format!("{} {} {d}", r.task, r.modality),
        };
        out.push_str("| threshold |");
        for r in &first.rows {
            out.push_str(&format!(" {} |", label(r)));
        }
        out.push_str("\n|---|");
        out.push_str(&"---|".repeat(first.rows.len()));
        out.push('\n');
        for c in &self.candidates {
            out.push_str(&format!("| {} |", name(c.stop_threshold)));
            for r in &c.rows {
                out.push_str(&format!(
                    " {:.1} / {:.1} |",
                    100.0 * r.success,
                    100.0 * r.spl
                ));
            }
            out.push('\n');
        }
        out.push_str("\nChosen per modality: ");
        let chosen: Vec<String> = self
            .chosen
            .iter()
            .map(|(m, t)| format!("{m} {}", name(*t)))
            .collect();
        out.push_str(&chosen.join(", "));
        out.push('\n');
        out
    }
}

/// `zsel_train calibrate-stop`: sweeps `candidates` on `scenes`, writes `out.md` / `out.json`, and
/// with `write` stores the choice in the model's manifest.
#[allow(clippy::too_many_arguments)]
pub fn run_calibrate_stop(
    model_path: &Path,
    scenes: &SceneArgs,
    episodes: usize,
    seeds: u64,
    candidates: &[Option<f32>],
    out: &Path,
    write: bool,
    stop_source: Option<&str>,
    kernels: Kernels,
) -> Result<()> {
    if scenes.scene_seeds.is_none() && scenes.split == "test" {
        bail!(
            "calibrate-stop chooses decoding, so it must not see the test houses: pass --split val \
             (or an explicit --scene-seeds range)"
        )
    }
    let mut setup = EvalSetup::load(model_path, scenes, kernels)?;
    let source = parse_stop_source(stop_source.unwrap_or("policy"))?;
    setup.set_stop_source(source)?;
    let cells = default_cells(&[])?;
    let mut sweep = StopSweep {
        scenes: setup.scenes.description.clone(),
        weights: model_path.display().to_string(),
        candidates: Vec::new(),
        chosen: BTreeMap::new(),
        stop_source: source,
    };
    for &t in candidates {
        log(&format!(
            "STOP threshold {}",
            t.map_or("none".to_string(), |t| t.to_string())
        ));
        let rows = setup.evaluate(&cells, episodes, seeds, &[AgentKind::Zsel], true, &|_| t)?;
        sweep.candidates.push(Candidate {
            stop_threshold: t,
            rows,
        });
    }
    sweep.chosen = choose(&sweep.candidates);
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let (md, json) = (with_suffix(out, ".md"), with_suffix(out, ".json"));
    std::fs::write(&md, sweep.to_markdown())
        .with_context(|| format!("writing {}", md.display()))?;
    std::fs::write(&json, serde_json::to_string_pretty(&sweep)?)
        .with_context(|| format!("writing {}", json.display()))?;
    log(&format!("wrote {} and {}", md.display(), json.display()));
    if write {
        let mut manifest = Manifest::read(model_path)?;
        let mut decoding = Decoding::uniform(None);
        decoding.stop_source = source;
        for m in cell_modalities(&cells) {
            if let Some(t) = sweep.chosen.get(m.name()) {
                decoding.set_stop_threshold_for(m, *t);
            }
        }
        manifest.decoding = decoding;
        manifest.write(model_path)?;
        log(&format!(
            "wrote the chosen thresholds into {}",
            model_path
                .join(zsel_node::model_files::MANIFEST_FILE)
                .display()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::SeedResult;

    fn row(task: &str, modality: &str, success: f64, spl: f64) -> ResultRow {
        ResultRow::from_seeds(
            task,
            modality,
            "all",
            AgentKind::Zsel,
            vec![SeedResult {
                seed: 0,
                episodes: 10,
                success,
                spl,
            }],
        )
    }

    #[test]
    fn each_modality_gets_its_best_candidate_by_mean_success_then_spl() {
        let c = |t, image: f64, sketch: f64, room: f64, spl: f64| Candidate {
            stop_threshold: t,
            rows: vec![
                row("imagenav", "image", image, 0.1),
                row("objectnav", "sketch", sketch, spl),
                row("objectnav", "label", 0.2, 0.1),
                row("roomnav", "label", room, 0.1),
            ],
        };
        let sweep = [
            c(None, 0.10, 0.09, 0.10, 0.05),
            c(Some(0.4), 0.27, 0.00, 0.20, 0.0),
            c(Some(0.2), 0.20, 0.09, 0.15, 0.06),
        ];
        let chosen = choose(&sweep);
        assert_eq!(chosen["image"], Some(0.4));
        assert_eq!(chosen["label"], Some(0.4)); // mean over ObjectNav and RoomNav label cells
        assert_eq!(chosen["sketch"], Some(0.2)); // tie on success, better SPL
        let md = StopSweep {
            scenes: "val".into(),
            weights: "w".into(),
            candidates: sweep.to_vec(),
            chosen,
            stop_source: StopSource::Policy,
        }
        .to_markdown();
        assert!(md.contains("| none |") && md.contains("image 0.4"), "{md}");
    }

    #[test]
    fn candidates_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_candidates("none, 0.25,1").unwrap(),
            vec![None, Some(0.25), Some(1.0)]
        );
        assert!(format!("{:#}", parse_candidates("0.2,x").unwrap_err()).contains("\"x\""));
        assert!(format!("{:#}", parse_candidates("1.5").unwrap_err()).contains("1.5"));
    }
}
