//! The run's plots, beside its camera figures: `latency.png` (the e2e
//! latency's histogram, and the CDFs of e2e and of each hop) and
//! `timeline.png` (deadline misses and the e2e p50/p99 of each second).
//! Drawn with plotters into an RGB buffer and saved with `png`; the text
//! uses the font shipped in `assets/` (no system font).

use crate::metrics::{Latency, Metrics};
use crate::status::Second;
use plotters::prelude::*;
use std::path::Path;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

type Res = anyhow::Result<()>;

fn save(buf: &[u8], (w, h): (u32, u32), path: &Path) -> Res {
    let file = std::fs::File::create(path)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header()?;
    wr.write_image_data(buf)?;
    wr.finish()?;
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plotting: {e:?}")
}

/// Draws a chart's series labels at `pos`.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    c: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Res
where
    DB::ErrorType: 'static,
{
    c.configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FAMILY, 13))
        .draw()
        .map_err(err)
}

/// The series colours: e2e, then the four hops.
const COLOURS: [RGBColor; 5] = [
    RGBColor(20, 20, 20),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

/// Writes `latency.png` into `dir`; `title` names the run.
pub fn latency(m: &Metrics, period_us: u64, title: &str, dir: &Path) -> Res {
    register_font();
    let series: [(&str, &Latency); 5] = [
        ("e2e", &m.e2e),
        ("servo → camera", &m.servo_to_camera),
        ("camera → tracker", &m.camera_to_tracker),
        ("tracker → controller", &m.tracker_to_controller),
        ("controller → servo", &m.controller_to_servo),
    ];
    let e = m.e2e.percentiles();
    if e.count == 0 {
        return Ok(());
    }
    // The x range: to the e2e p99.9, at least the period's tenth.
    let x_max = (e.p999 * 1.15).max(period_us as f64 * 0.1);
    let (w, h) = (1400u32, 600u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, (FAMILY, 20)).map_err(err)?;
        let (left, right) = root.split_horizontally(w / 2);

        // Histogram of e2e, 2 µs bins (or coarser for long tails).
        let bin = (x_max / 150.0).max(1.0);
        let bins = (x_max / bin).ceil() as usize + 1;
        let mut counts = vec![0u64; bins];
        let mut prev = 0.0;
        for (x, share) in m.e2e.cdf() {
            let k = ((x / bin) as usize).min(bins - 1);
            let n = ((share - prev) * e.count as f64).round() as u64;
            counts[k] += n;
            prev = share;
        }
        let y_max = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut c = ChartBuilder::on(&left)
            .margin(15)
            .caption(
                format!(
                    "e2e: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs ({} cycles)",
                    e.p50, e.p99, e.max, e.count
                ),
                (FAMILY, 16),
            )
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .map_err(err)?;
        c.configure_mesh()
            .x_desc("JointState sent → command at the servo, µs")
            .y_desc(format!("cycles per {bin:.0} µs"))
            .label_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        c.draw_series(counts.iter().enumerate().map(|(k, &n)| {
            let x0 = k as f64 * bin;
            Rectangle::new(
                [(x0, 0.0), (x0 + bin, n as f64)],
                COLOURS[1].mix(0.7).filled(),
            )
        }))
        .map_err(err)?;
        for (p, label, colour) in [(e.p50, "p50", BLACK), (e.p99, "p99", COLOURS[4])] {
            c.draw_series(std::iter::once(PathElement::new(
                vec![(p, 0.0), (p, y_max)],
                colour.stroke_width(2),
            )))
            .map_err(err)?
            .label(format!("{label} {p:.0} µs"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        }
        legend(&mut c, SeriesLabelPosition::UpperRight)?;

        // CDFs.
        let mut c = ChartBuilder::on(&right)
            .margin(15)
            .caption("CDF of e2e and of each hop", (FAMILY, 16))
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(err)?;
        c.configure_mesh()
            .x_desc("µs")
            .y_desc("share of cycles at or below")
            .label_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        for (i, (name, l)) in series.iter().enumerate() {
            let pts = l.cdf();
            if pts.is_empty() {
                continue;
            }
            let p = l.percentiles();
            let colour = COLOURS[i];
            let mut line = vec![(0.0, 0.0)];
            line.extend(pts.into_iter().filter(|(x, _)| *x <= x_max));
            c.draw_series(LineSeries::new(line, colour.stroke_width(2)))
                .map_err(err)?
                .label(format!("{name}: p50 {:.0}, p99 {:.0} µs", p.p50, p.p99))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        c.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.99), (x_max, 0.99)],
            BLACK.mix(0.4).stroke_width(1),
        )))
        .map_err(err)?;
        legend(&mut c, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(err)?;
    }
    save(&buf, (w, h), &dir.join("latency.png"))
}

/// Writes `timeline.png` into `dir`: each second's misses, and its e2e
/// p50 and p99 against the period.
pub fn timeline(seconds: &[Second], period_us: u64, title: &str, dir: &Path) -> Res {
    register_font();
    if seconds.is_empty() {
        return Ok(());
    }
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, (FAMILY, 20)).map_err(err)?;
        let (top, bottom) = root.split_vertically(h * 2 / 5);
        let t_max = seconds.last().map_or(1.0, |s| s.t_s).max(1.0) + 0.5;
        let total: u64 = seconds.iter().map(|s| s.misses).sum();
        let cycles: u64 = seconds.iter().map(|s| s.cycles).sum();
        let m_max = seconds.iter().map(|s| s.misses).max().unwrap_or(0).max(1) as f64 * 1.2;
        let mut c = ChartBuilder::on(&top)
            .margin(15)
            .caption(
                format!(
                    "deadline misses per second: {total} of {cycles} cycles ({:.3} %)",
                    total as f64 * 100.0 / cycles.max(1) as f64
                ),
                (FAMILY, 16),
            )
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..m_max)
            .map_err(err)?;
        c.configure_mesh()
            .y_desc("misses")
            .label_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        c.draw_series(seconds.iter().filter(|s| s.misses > 0).map(|s| {
            Rectangle::new(
                [(s.t_s - 0.9, 0.0), (s.t_s - 0.1, s.misses as f64)],
                COLOURS[4].filled(),
            )
        }))
        .map_err(err)?;

        let y_max = seconds
            .iter()
            .map(|s| s.p99_us)
            .fold(period_us as f64, f64::max)
            * 1.1;
        let mut c = ChartBuilder::on(&bottom)
            .margin(15)
            .caption("e2e latency per second", (FAMILY, 16))
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..y_max)
            .map_err(err)?;
        c.configure_mesh()
            .x_desc("s after the group was up")
            .y_desc("µs")
            .label_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        for (i, (name, f)) in [
            ("p50", (|s: &Second| s.p50_us) as fn(&Second) -> f64),
            ("p99", |s: &Second| s.p99_us),
        ]
        .into_iter()
        .enumerate()
        {
            let colour = COLOURS[1 + i];
            c.draw_series(LineSeries::new(
                seconds.iter().map(|s| (s.t_s, f(s))),
                colour.stroke_width(2),
            ))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        }
        c.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, period_us as f64), (t_max, period_us as f64)],
            COLOURS[4].stroke_width(1),
        )))
        .map_err(err)?
        .label(format!("period {period_us} µs"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], COLOURS[4]));
        legend(&mut c, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(err)?;
    }
    save(&buf, (w, h), &dir.join("timeline.png"))
}

/// Saves `canvas` at `path` with `title` and a legend (a coloured line and
/// a label per entry) drawn over its top-left corner.
pub fn with_legend(
    canvas: &vm_raster::Canvas,
    title: &str,
    legend: &[(&str, vm_raster::Rgb)],
    path: &Path,
) -> Res {
    register_font();
    let (w, h) = (canvas.width(), canvas.height());
    let mut buf = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let vm_raster::Rgb(r, g, b) = canvas.pixel(x, y);
            buf.extend_from_slice(&[r, g, b]);
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let line_h = 15i32;
        let box_w = 250i32;
        let box_h = line_h * (legend.len() as i32 + 1) + 8;
        root.draw(&Rectangle::new(
            [(4, 4), (4 + box_w, 4 + box_h)],
            WHITE.mix(0.8).filled(),
        ))
        .map_err(err)?;
        let font = (FAMILY, 13).into_font();
        root.draw(&Text::new(
            title.to_string(),
            (10, 8),
            font.clone().color(&BLACK),
        ))
        .map_err(err)?;
        for (i, (label, c)) in legend.iter().enumerate() {
            let y = 8 + line_h * (i as i32 + 1) + 6;
            let colour = RGBColor(c.0, c.1, c.2);
            root.draw(&PathElement::new(
                vec![(10, y), (30, y)],
                colour.stroke_width(3),
            ))
            .map_err(err)?;
            root.draw(&Text::new(
                label.to_string(),
                (36, y - 7),
                font.clone().color(&BLACK),
            ))
            .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    save(&buf, (w, h), path)
}
