//! The fuel and latency distribution plot: one empirical CDF per measured column, as SVG.

use plotters::prelude::*;

use crate::Distribution;

fn color(role: &str) -> RGBColor {
    match role {
        "candidate" => RGBColor(0x1f, 0x6f, 0xb4),
        "baseline" => RGBColor(0xd9, 0x6b, 0x00),
        "promoted" => RGBColor(0x2c, 0x8a, 0x2c),
        _ => RGBColor(0x70, 0x70, 0x70),
    }
}

/// Step points of the empirical CDF of sorted `values`.
fn ecdf(values: &[u64]) -> Vec<(f64, f64)> {
    let n = values.len() as f64;
    let mut pts = Vec::with_capacity(values.len() * 2 + 1);
    let mut prev = 0.0;
    if let Some(first) = values.first() {
        pts.push((*first as f64, 0.0));
    }
    for (i, v) in values.iter().enumerate() {
        let x = *v as f64;
        let y = (i + 1) as f64 / n;
        pts.push((x, prev));
        pts.push((x, y));
        prev = y;
    }
    pts
}

/// One empirical-CDF chart of `pick(distribution)` for every distribution, as an SVG document.
/// `Err` is a one-line reason (the card then says the plot is not available).
pub(crate) fn ecdf_svg(
    title: &str,
    x_desc: &str,
    dists: &[Distribution],
    pick: fn(&Distribution) -> &[u64],
) -> Result<String, String> {
    let series: Vec<(&str, &[u64])> = dists
        .iter()
        .map(|d| (d.role.as_str(), pick(d)))
        .filter(|(_, v)| !v.is_empty())
        .collect();
    if series.is_empty() {
        return Err("no measured column has results".to_owned());
    }
    let max = series
        .iter()
        .filter_map(|(_, v)| v.last().copied())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let min = series
        .iter()
        .filter_map(|(_, v)| v.first().copied())
        .min()
        .unwrap_or(0) as f64;
    let lo = (min - (max - min) * 0.05).max(0.0);
    let hi = max + (max - min).max(1.0) * 0.05;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (540, 320)).into_drawing_area();
        let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(52)
            .build_cartesian_2d(lo..hi, 0f64..1.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("fraction of checkpoints")
            .x_labels(5)
            .y_labels(6)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .draw()
            .map_err(e)?;
        for (role, values) in &series {
            let c = color(role);
            chart
                .draw_series(LineSeries::new(ecdf(values), c.stroke_width(2)))
                .map_err(e)?
                .label(format!("{role} (n={})", values.len()))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecdf_steps_end_at_one() {
        let pts = ecdf(&[1, 2, 2, 5]);
        assert_eq!(pts.first(), Some(&(1.0, 0.0)));
        assert_eq!(pts.last(), Some(&(5.0, 1.0)));
        assert!(pts.windows(2).all(|w| w[0].1 <= w[1].1));
    }

    #[test]
    fn svg_names_every_series() {
        let d = |role: &str, fuel: Vec<u64>| Distribution {
            role: role.to_owned(),
            wall_us: fuel.clone(),
            fuel,
        };
        let svg = ecdf_svg(
            "fuel",
            "fuel per invocation",
            &[
                d("candidate", vec![10, 20, 30]),
                d("baseline", vec![15, 25]),
            ],
            |d| &d.fuel,
        )
        .unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
        assert!(svg.contains("candidate (n=3)") && svg.contains("baseline (n=2)"));
        assert!(ecdf_svg("fuel", "x", &[], |d| &d.fuel).is_err());
    }
}
