//! Learning curves as a PNG: a grid of panels, each plotting one or more CSV columns against the
//! progress column (raw values faint, an exponential moving average bold), with titles and ranges.

use std::path::Path;

use anyhow::{bail, Context, Result};
use image::{Rgb, RgbImage};

use crate::csv_log::read_csv;
use crate::font5x7::{glyph, text_width};

/// One panel: a title and the columns drawn in it.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Shown above the panel.
    pub title: String,
    /// CSV column names plotted in this panel.
    pub columns: Vec<String>,
}

impl Panel {
    /// A panel titled `title` with these columns.
    pub fn new(title: &str, columns: &[&str]) -> Self {
        Panel {
            title: title.to_string(),
            columns: columns.iter().map(|s| s.to_string()).collect(),
        }
    }
}

const PANEL_W: u32 = 360;
const PANEL_H: u32 = 230;
const MARGIN_L: u32 = 64;
const MARGIN_R: u32 = 12;
const MARGIN_T: u32 = 24;
const MARGIN_B: u32 = 28;
const COLORS: [[u8; 3]; 5] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
];

/// Reads `csv` and writes `png` with one panel per entry of `panels`, x = column `x_column`.
/// Panels whose columns are missing from the CSV are an error naming the column.
pub fn plot_csv(csv: &Path, x_column: &str, panels: &[Panel], png: &Path) -> Result<()> {
    let (cols, rows) = read_csv(csv)?;
    let col = |name: &str| {
        cols.iter().position(|c| c == name).with_context(|| {
            format!(
                "csv {} has no column {name}; it has {cols:?}",
                csv.display()
            )
        })
    };
    let xi = col(x_column)?;
    let xs: Vec<f64> = rows.iter().map(|r| r[xi]).collect();
    let mut series = Vec::new();
    for p in panels {
        let mut ys = Vec::new();
        for c in &p.columns {
            let ci = col(c)?;
            ys.push((c.clone(), rows.iter().map(|r| r[ci]).collect::<Vec<f64>>()));
        }
        series.push((p.title.clone(), ys));
    }
    let img = render(x_column, &xs, &series)?;
    if let Some(dir) = png.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    img.save(png)
        .with_context(|| format!("writing {}", png.display()))?;
    Ok(())
}

type Series = (String, Vec<f64>);

fn render(x_label: &str, xs: &[f64], panels: &[(String, Vec<Series>)]) -> Result<RgbImage> {
    if panels.is_empty() {
        bail!("no panels to plot");
    }
    let ncols = panels.len().min(2) as u32;
    let nrows = (panels.len() as u32).div_ceil(ncols);
    let mut img = RgbImage::from_pixel(ncols * PANEL_W, nrows * PANEL_H, Rgb([255, 255, 255]));
    for (i, (title, series)) in panels.iter().enumerate() {
        let ox = (i as u32 % ncols) * PANEL_W;
        let oy = (i as u32 / ncols) * PANEL_H;
        draw_panel(&mut img, ox, oy, title, x_label, xs, series);
    }
    Ok(img)
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo <= hi).then_some(if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    })
}

fn ema(ys: &[f64], alpha: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(ys.len());
    let mut acc: Option<f64> = None;
    for &y in ys {
        if y.is_finite() {
            acc = Some(match acc {
                None => y,
                Some(a) => alpha * a + (1.0 - alpha) * y,
            });
        }
        out.push(acc.unwrap_or(f64::NAN));
    }
    out
}

fn draw_panel(
    img: &mut RgbImage,
    ox: u32,
    oy: u32,
    title: &str,
    x_label: &str,
    xs: &[f64],
    series: &[Series],
) {
    let (x0, y0) = (ox + MARGIN_L, oy + MARGIN_T);
    let (w, h) = (PANEL_W - MARGIN_L - MARGIN_R, PANEL_H - MARGIN_T - MARGIN_B);
    let axis = Rgb([60, 60, 60]);
    draw_text(img, ox + MARGIN_L, oy + 6, title, Rgb([0, 0, 0]), 1);
    for x in x0..=x0 + w {
        put(img, x as i64, (y0 + h) as i64, axis);
    }
    for y in y0..=y0 + h {
        put(img, x0 as i64, y as i64, axis);
    }
    let Some((xmin, xmax)) = finite_range(xs.iter().copied()) else {
        draw_text(img, x0 + 8, y0 + h / 2, "NO DATA", axis, 1);
        return;
    };
    let Some((ymin, ymax)) = finite_range(series.iter().flat_map(|(_, ys)| ys.iter().copied()))
    else {
        draw_text(img, x0 + 8, y0 + h / 2, "NO DATA", axis, 1);
        return;
    };
    let px = |x: f64| x0 as f64 + (x - xmin) / (xmax - xmin) * w as f64;
    let py = |y: f64| (y0 + h) as f64 - (y - ymin) / (ymax - ymin) * h as f64;
    // Range labels.
    let label_y = |img: &mut RgbImage, v: f64, y: u32| {
        let s = short_number(v);
        let tw = text_width(&s, 1);
        draw_text(
            img,
            x0.saturating_sub(tw + 4),
            y.saturating_sub(3),
            &s,
            axis,
            1,
        );
    };
    label_y(img, ymax, y0);
    label_y(img, ymin, y0 + h);
    draw_text(img, x0, y0 + h + 6, &short_number(xmin), axis, 1);
    let xs_max = short_number(xmax);
    draw_text(
        img,
        (x0 + w).saturating_sub(text_width(&xs_max, 1)),
        y0 + h + 6,
        &xs_max,
        axis,
        1,
    );
    let xl = x_label.to_string();
    draw_text(
        img,
        x0 + w / 2 - text_width(&xl, 1) / 2,
        y0 + h + 17,
        &xl,
        axis,
        1,
    );
    for (k, (name, ys)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        let faint = Rgb([
            (c[0] as u16 * 2 / 5 + 153) as u8,
            (c[1] as u16 * 2 / 5 + 153) as u8,
            (c[2] as u16 * 2 / 5 + 153) as u8,
        ]);
        polyline(img, xs, ys, &px, &py, faint);
        polyline(img, xs, &ema(ys, 0.8), &px, &py, Rgb(c));
        if series.len() > 1 {
            draw_text(img, x0 + 6, y0 + 4 + 10 * k as u32, name, Rgb(c), 1);
        }
    }
}

fn polyline(
    img: &mut RgbImage,
    xs: &[f64],
    ys: &[f64],
    px: &dyn Fn(f64) -> f64,
    py: &dyn Fn(f64) -> f64,
    c: Rgb<u8>,
) {
    let mut prev: Option<(f64, f64)> = None;
    for (x, y) in xs.iter().zip(ys) {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let p = (px(*x), py(*y));
        match prev {
            Some(q) => line(img, q, p, c),
            None => put(img, p.0 as i64, p.1 as i64, c),
        }
        prev = Some(p);
    }
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        put(
            img,
            (a.0 + t * (b.0 - a.0)).round() as i64,
            (a.1 + t * (b.1 - a.1)).round() as i64,
            c,
        );
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Draws `text` with its top-left corner at (x, y).
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, c: Rgb<u8>, scale: u32) {
    for (i, ch) in text.chars().enumerate() {
        let Some(g) = glyph(ch).or_else(|| glyph('_')) else {
            continue;
        };
        let cx = x + i as u32 * 6 * scale;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5u32 {
                if bits & (0x10 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(
                                img,
                                (cx + col * scale + dx) as i64,
                                (y + row as u32 * scale + dy) as i64,
                                c,
                            );
                        }
                    }
                }
            }
        }
    }
}

/// A compact number for axis labels: 1.2M, 35K, 0.123, -4.5.
pub fn short_number(v: f64) -> String {
    let a = v.abs();
    if a >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if a >= 1e4 {
        format!("{:.0}K", v / 1e3)
    } else if a >= 100.0 || v.fract() == 0.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csv_log::CsvLog;

    #[test]
    fn writes_a_png_with_curves_drawn() {
        let d = std::env::temp_dir().join(format!("zsel_curves_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let csv = d.join("log.csv");
        let mut log = CsvLog::open(&csv, &["step", "reward", "success"], None).unwrap();
        for i in 0..50 {
            log.append(&[i as f64 * 1000.0, (i as f64).sin(), i as f64 / 50.0])
                .unwrap();
        }
        let png = d.join("curves.png");
        plot_csv(
            &csv,
            "step",
            &[
                Panel::new("reward", &["reward"]),
                Panel::new("success", &["success"]),
            ],
            &png,
        )
        .unwrap();
        let img = image::open(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (2 * PANEL_W, PANEL_H));
        // The strong series colour appears inside the first panel's plot area.
        let blue = img.pixels().filter(|p| p.0 == COLORS[0]).count();
        assert!(blue > 100, "{blue} curve pixels");
        let err = plot_csv(&csv, "step", &[Panel::new("x", &["spl"])], &png)
            .unwrap_err()
            .to_string();
        assert!(err.contains("spl"), "{err}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short_number(1_234_567.0), "1.2M");
        assert_eq!(short_number(35_000.0), "35K");
        assert_eq!(short_number(0.1234), "0.123");
        assert_eq!(short_number(-4.5), "-4.50");
        assert_eq!(short_number(3.0), "3");
    }
}
