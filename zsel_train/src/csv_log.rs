//! The training log: one CSV row per logged interval, flushed at once. Its first column is the
//! progress key (e.g. env steps); on resume, rows written after the checkpoint are dropped, so the
//! log matches the weights after a `kill -9`.

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// An open CSV log.
pub struct CsvLog {
    path: PathBuf,
    columns: Vec<String>,
    file: File,
}

impl CsvLog {
    /// Opens `path` for appending rows of `columns`. With `keep_up_to = Some(k)`, existing rows
    /// whose key (first column) exceeds `k` are dropped (resume); with `None` the file is started
    /// anew. An existing file with other columns is an error naming the file.
    pub fn open(path: &Path, columns: &[&str], keep_up_to: Option<f64>) -> Result<Self> {
        if columns.is_empty() {
            bail!("csv log {}: no columns", path.display());
        }
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let header = columns.join(",");
        let mut kept = Vec::new();
        if let (Some(limit), true) = (keep_up_to, path.exists()) {
            let (cols, rows) = read_csv(path)?;
            if cols.join(",") != header {
                bail!(
                    "csv log {}: columns {:?} differ from {:?}",
                    path.display(),
                    cols,
                    columns
                );
            }
            kept = rows.into_iter().filter(|r| r[0] <= limit).collect();
        }
        let mut text = format!("{header}\n");
        for row in &kept {
            text.push_str(&format_row(row));
        }
        let tmp = path.with_extension("csv.tmp");
        fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
        fs::rename(&tmp, path).with_context(|| format!("renaming {}", tmp.display()))?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok(CsvLog {
            path: path.to_path_buf(),
            columns: columns.iter().map(|s| s.to_string()).collect(),
            file,
        })
    }

    /// Appends one row (one value per column) and flushes it.
    pub fn append(&mut self, values: &[f64]) -> Result<()> {
        if values.len() != self.columns.len() {
            bail!(
                "csv log {}: {} values for {} columns",
                self.path.display(),
                values.len(),
                self.columns.len()
            );
        }
        self.file
            .write_all(format_row(values).as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.file.flush()?;
        Ok(())
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn format_row(values: &[f64]) -> String {
    let mut s = values
        .iter()
        .map(|v| format_value(*v))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    s
}

fn format_value(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:.6}")
    }
}

/// Reads a numeric CSV: (column names, rows). Empty cells read as NaN; a torn last line (a
/// process killed mid-write) is skipped; any other bad cell is an error naming line and column.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let f = File::open(path).with_context(|| format!("opening csv {}", path.display()))?;
    let mut lines = BufReader::new(f).lines();
    let header = lines
        .next()
        .with_context(|| format!("csv {} is empty", path.display()))??;
    let cols: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let all: Vec<String> = lines.collect::<std::io::Result<_>>()?;
    let mut rows = Vec::with_capacity(all.len());
    for (i, line) in all.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        let last = i + 1 == all.len();
        if cells.len() != cols.len() {
            if last {
                break;
            }
            bail!(
                "csv {} line {}: {} cells, header has {}",
                path.display(),
                i + 2,
                cells.len(),
                cols.len()
            );
        }
        let mut row = Vec::with_capacity(cells.len());
        for (c, cell) in cells.iter().enumerate() {
            let cell = cell.trim();
            if cell.is_empty() {
                row.push(f64::NAN);
                continue;
            }
            match cell.parse::<f64>() {
                Ok(v) => row.push(v),
                Err(_) if last => return Ok((cols, rows)),
                Err(_) => bail!(
                    "csv {} line {} column {}: not a number: {cell:?}",
                    path.display(),
                    i + 2,
                    cols[c]
                ),
            }
        }
        rows.push(row);
    }
    Ok((cols, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("zsel_csv_{tag}_{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d.join("log.csv")
    }

    #[test]
    fn resume_drops_rows_after_the_checkpoint() {
        let p = tmp("resume");
        let mut log = CsvLog::open(&p, &["step", "reward"], None).unwrap();
        for s in 1..=5 {
            log.append(&[s as f64 * 100.0, s as f64 * 0.5]).unwrap();
        }
        drop(log);
        let mut log = CsvLog::open(&p, &["step", "reward"], Some(300.0)).unwrap();
        log.append(&[400.0, 9.0]).unwrap();
        let (cols, rows) = read_csv(&p).unwrap();
        assert_eq!(cols, vec!["step", "reward"]);
        assert_eq!(
            rows,
            vec![
                vec![100.0, 0.5],
                vec![200.0, 1.0],
                vec![300.0, 1.5],
                vec![400.0, 9.0]
            ]
        );
        fs::remove_dir_all(p.parent().unwrap()).unwrap();
    }

    #[test]
    fn torn_last_line_is_skipped_and_mismatches_are_errors() {
        let p = tmp("torn");
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(&p, "step,reward\n1,2\n2,").unwrap();
        let (_, rows) = read_csv(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(rows[1][1].is_nan());
        fs::write(&p, "step,reward\n1,2\n2,3,4\n").unwrap();
        assert!(read_csv(&p).is_ok());
        fs::write(&p, "step,reward\n1,x\n2,3\n").unwrap();
        let err = read_csv(&p).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("reward"), "{err}");
        fs::write(&p, "a,b\n1,2\n").unwrap();
        assert!(CsvLog::open(&p, &["step", "reward"], Some(1.0))
            .err()
            .expect("mismatched columns")
            .to_string()
            .contains("columns"));
        let mut log = CsvLog::open(&p, &["step"], None).unwrap();
        assert!(log.append(&[1.0, 2.0]).is_err());
        fs::remove_dir_all(p.parent().unwrap()).unwrap();
    }
}
