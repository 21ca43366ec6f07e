//! SVG plots of a simulation trace, like the paper's figures: the tracking error, the reference
//! and the output, the input, and the estimates.

use gearforge_core::scenario::LimitCycle;
use gearforge_core::sim::Trace;
use plotters::prelude::*;

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn range(series: &[&[f64]]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for v in s.iter().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    // A constant series (an estimate the design holds) gets an axis of 1 % of its value either
    // side, not one of its last digits; one that moves, however little, is shown as it moves.
    let pad = if hi == lo {
        if hi == 0.0 { 1.0 } else { 0.01 * hi.abs() }
    } else {
        ((hi - lo) * 0.05).max(1e-12 * hi.abs().max(lo.abs()).max(1e-300))
    };
    (lo - pad, hi + pad)
}

/// A y-axis label with enough digits that ticks a tenth of the axis apart read differently: an
/// estimate that moves by 1e-6 around 1 gets labels like 0.9999990, not a column of 1.0.
fn tick_label(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let mag = lo.abs().max(hi.abs()).max(span);
    let digits = ((mag / span).log10().ceil() as i32 + 2).clamp(2, 15);
    // A tick at zero that the axis arithmetic left at 1e-21 reads as 0.
    let v = if v.abs() < 1e-12 * span { 0.0 } else { v };
    if (1e-3..1e5).contains(&mag) {
        let decimals = (digits - 1 - mag.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.*e}", (digits - 1) as usize)
    }
}

type Panel<'a> = (&'a str, Vec<(&'a str, &'a [f64])>);

fn draw(trace: &Trace, title: &str, panels: &[Panel<'_>], svg: &mut String) -> Result<(), String> {
    let height = 230 * panels.len() as u32 + 40;
    let root = SVGBackend::with_string(svg, (900, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    let t0 = trace.t.first().copied().unwrap_or(0.0);
    let t1 = trace.t.last().copied().unwrap_or(1.0).max(t0 + 1e-9);
    for (area, (caption, series)) in areas.iter().zip(panels) {
        let vals: Vec<&[f64]> = series.iter().map(|s| s.1).collect();
        let (lo, hi) = range(&vals);
        let mut chart = ChartBuilder::on(area)
            .caption(*caption, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(85)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(|e| e.to_string())?;
        let label = |v: &f64| tick_label(*v, lo, hi);
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_label_formatter(&label)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (name, ys)) in series.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            let pts = trace
                .t
                .iter()
                .zip(ys.iter())
                .filter(|(_, y)| y.is_finite())
                .map(|(t, y)| (*t, *y));
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(1)))
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// The trace as one SVG document: error, reference and output, the input u (its title naming
/// `cycle`, the verdict's limit cycle, when there is one), (if any) the estimates, and (with a
/// sensor) the estimator's error in each derivative.
/// `scales` is each estimate's physical value of one unit (a lumped unknown's nominal value,
/// 1 for a coefficient), named in its panel's title; `motion`, how the output moves, gives
/// the estimator's error its units.
pub fn svg(
    trace: &Trace,
    title: &str,
    scales: &[f64],
    cycle: Option<&LimitCycle>,
    motion: crate::core::model::Motion,
) -> String {
    let names: Vec<String> = trace
        .estimate_names
        .iter()
        .enumerate()
        .map(|(i, n)| match scales.get(i) {
            Some(k) if *k != 1.0 => format!("hat {n} (ratio to its nominal {k:.4e})"),
            _ => format!("hat {n}"),
        })
        .collect();
    // The input, and the verdict's limit cycle in its title when the run holds one.
    let input = match cycle {
        Some(c) => format!("input u: limit cycle, {c}"),
        None => "input u".to_owned(),
    };
    let mut panels: Vec<Panel<'_>> = vec![
        ("tracking error e = w - y", vec![("e", &trace.e)]),
        (
            "reference w and output y",
            vec![("w", &trace.w), ("y", &trace.y)],
        ),
        (input.as_str(), vec![("u", &trace.u)]),
    ];
    // One panel per estimate (their scales differ, as in the paper's Figs. 5 and 6), or one
    // shared panel when there are many.
    if trace.estimates.len() <= 4 {
        for (n, c) in names.iter().zip(&trace.estimates) {
            panels.push((n.as_str(), vec![(n.as_str(), c.as_slice())]));
        }
    } else {
        panels.push((
            "estimates",
            names
                .iter()
                .zip(&trace.estimates)
                .map(|(n, c)| (n.as_str(), c.as_slice()))
                .collect(),
        ));
    }
    // The estimator's own error, one panel per derivative (their scales differ by the
    // bandwidth's powers).
    let errs: Vec<String> = (0..trace.state_error.len())
        .map(|i| match i {
            0 => format!("estimator error in y ({})", motion.derivative(0)),
            1 => format!("estimator error in y' ({})", motion.derivative(1)),
            i => format!("estimator error in y^({i}) ({})", motion.derivative(i)),
        })
        .collect();
    for (label, c) in errs.iter().zip(&trace.state_error) {
        panels.push((label.as_str(), vec![("xhat - x", c.as_slice())]));
    }
    let mut out = String::new();
    if let Err(e) = draw(trace, title, &panels, &mut out) {
        out = format!("<svg xmlns=\"http://www.w3.org/2000/svg\"><text>{e}</text></svg>");
    }
    if !out.ends_with('\n') {
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{range, tick_label};

    #[test]
    fn a_constant_series_gets_an_axis_of_its_own_scale() {
        // An estimate held at 1: 0.99 .. 1.01, readable with three digits.
        let held = [1.0; 4];
        assert_eq!(range(&[&held]), (0.99, 1.01));
        assert_eq!(range(&[&[0.0; 3]]), (-1.0, 1.0));
        // One that moves by 1e-6 keeps an axis of its motion (5 % margins).
        let (lo, hi) = range(&[&[1.0, 1.0 + 1e-6]]);
        assert!((lo - (1.0 - 5e-8)).abs() < 1e-15 && (hi - (1.0 + 1.05e-6)).abs() < 1e-15);
    }

    #[test]
    fn tick_labels_resolve_the_axis() {
        // A range of 1e-6 around 1: neighbouring ticks must print differently.
        let (lo, hi) = (0.999_999, 1.0);
        assert_ne!(
            tick_label(0.999_999_2, lo, hi),
            tick_label(0.999_999_3, lo, hi)
        );
        assert_eq!(tick_label(0.05, 0.0, 0.1), "0.05");
        assert_eq!(tick_label(2.5e-7, 0.0, 1e-6), "2.5e-7");
        assert_eq!(tick_label(1.5e6, 0.0, 2e6), "1.5e6");
        // The zero tick of an axis from -2.5e-5 to 2e-5, computed as -3.4e-21.
        assert_eq!(tick_label(-3.4e-21, -2.5e-5, 2e-5), "0.0e0");
    }
}
