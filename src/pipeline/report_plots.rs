//! The report's plots as SVG (RUN/report/*.svg, drawn in report.md): the fit's losses over its
//! steps, Table I as curves over the number of new views per method, Table II as bars per
//! method. Plain SVG text, no plotting dependency; a figure that cannot be computed is left
//! out of its plot (a gap in a curve, no bar), never drawn as 0.

use std::fmt::Write as _;

const WIDTH: f64 = 640.0;
const HEIGHT: f64 = 340.0;
/// Plot area margins: left, right, top, bottom.
const MARGIN: [f64; 4] = [64.0, 210.0, 36.0, 68.0];

/// One named series of (x, y) points; `None` is a gap.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, Option<f64>)>,
}

/// The y axis: linear, or logarithmic (base 10; non-positive values are gaps).
#[derive(Clone, Copy, PartialEq)]
pub enum Scale {
    Linear,
    Log,
}

fn colour(i: usize) -> String {
    let [r, g, b] = crate::base::palette(i);
    format!("rgb({r},{g},{b})")
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The SVG header, the title and the axis labels.
fn frame(title: &str, x_label: &str, y_label: &str) -> String {
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{HEIGHT}\" \
         font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" \
         fill=\"white\"/>\n"
    );
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">{}</text>",
        (MARGIN[0] + WIDTH - MARGIN[1]) / 2.0,
        escape(title)
    );
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
        (MARGIN[0] + WIDTH - MARGIN[1]) / 2.0,
        HEIGHT - 10.0,
        escape(x_label)
    );
    let _ = writeln!(
        s,
        "<text x=\"14\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 14 {})\">{}</text>",
        HEIGHT / 2.0,
        HEIGHT / 2.0,
        escape(y_label)
    );
    s
}

/// Where `v` lies in `lo..hi` mapped onto `a..b`.
fn map(v: f64, (lo, hi): (f64, f64), (a, b): (f64, f64)) -> f64 {
    if hi > lo {
        a + (v - lo) / (hi - lo) * (b - a)
    } else {
        (a + b) / 2.0
    }
}

/// The range of `values`, or `None` when there is none.
fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |r, v| {
        Some(r.map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v))))
    })
}

/// An x axis: its range, where its ticks go and how they read.
struct XAxis<'a> {
    range: (f64, f64),
    at: &'a [f64],
    label: &'a dyn Fn(f64) -> String,
}

/// The plot area's frame, five y ticks labelled with `y_label` and the x axis's ticks.
fn ticks(s: &mut String, x_axis: XAxis, y: (f64, f64), y_label: &dyn Fn(f64) -> String) {
    let XAxis {
        range: x,
        at: x_at,
        label: x_label,
    } = x_axis;
    let (left, right) = (MARGIN[0], WIDTH - MARGIN[1]);
    let (top, bottom) = (MARGIN[2], HEIGHT - MARGIN[3]);
    let _ = writeln!(
        s,
        "<rect x=\"{left}\" y=\"{top}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>",
        right - left,
        bottom - top
    );
    for k in 0..5 {
        let f = k as f64 / 4.0;
        let py = bottom - f * (bottom - top);
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n\
             <line x1=\"{left}\" y1=\"{py:.1}\" x2=\"{right}\" y2=\"{py:.1}\" stroke=\"#ddd\"/>",
            left - 6.0,
            py + 4.0,
            escape(&y_label(y.0 + f * (y.1 - y.0))),
        );
    }
    for &v in x_at {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
            map(v, x, (left, right)),
            bottom + 16.0,
            escape(&x_label(v)),
        );
    }
}

/// Five evenly spaced values over `x`, or the data's own x values where there are at most
/// eight of them (numbers of views).
fn x_ticks(x: (f64, f64), data: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut values: Vec<f64> = data.collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    if values.len() <= 8 {
        values
    } else {
        (0..5).map(|k| x.0 + k as f64 / 4.0 * (x.1 - x.0)).collect()
    }
}

fn legend(s: &mut String, names: &[&str]) {
    for (i, name) in names.iter().enumerate() {
        let y = MARGIN[2] + 8.0 + 18.0 * i as f64;
        let x = WIDTH - MARGIN[1] + 12.0;
        let _ = writeln!(
            s,
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{}\"/>\n\
             <text x=\"{}\" y=\"{}\">{}</text>",
            y - 10.0,
            colour(i),
            x + 18.0,
            y,
            escape(name)
        );
    }
}

/// A line plot of `series` (the x axis logarithmic, base 2, where `log2_x`: numbers of
/// views); `None` when no series has a point to draw.
pub fn line_plot(
    title: &str,
    (x_label, log2_x): (&str, bool),
    y_label: &str,
    series: &[Series],
    scale: Scale,
) -> Option<String> {
    let x_of = |x: f64| if log2_x { x.log2() } else { x };
    let y_of = |v: f64| match scale {
        Scale::Linear => v.is_finite().then_some(v),
        Scale::Log => (v > 0.0 && v.is_finite()).then(|| v.log10()),
    };
    let drawn = |s: &Series| -> Vec<(f64, Option<f64>)> {
        s.points
            .iter()
            .map(|&(x, y)| (x_of(x), y.and_then(y_of)))
            .collect()
    };
    let all: Vec<Vec<(f64, Option<f64>)>> = series.iter().map(drawn).collect();
    let points = || all.iter().flatten().filter_map(|&(x, y)| Some((x, y?)));
    let x = range(points().map(|p| p.0))?;
    let y = range(points().map(|p| p.1))?;
    let mut s = frame(title, x_label, y_label);
    let y_text = |v: f64| match scale {
        Scale::Linear => format!("{v:.3}"),
        Scale::Log => format!("{:.2e}", 10f64.powf(v)),
    };
    let x_text = |v: f64| format!("{:.0}", if log2_x { v.exp2() } else { v });
    let at = x_ticks(x, points().map(|p| p.0));
    let x_axis = XAxis {
        range: x,
        at: &at,
        label: &x_text,
    };
    ticks(&mut s, x_axis, y, &y_text);
    let (left, right) = (MARGIN[0], WIDTH - MARGIN[1]);
    let (top, bottom) = (MARGIN[2], HEIGHT - MARGIN[3]);
    for (i, points) in all.iter().enumerate() {
        // a gap ends a polyline; a lone point still shows as a dot
        for run in points.split(|p| p.1.is_none()) {
            let xy: Vec<String> = run
                .iter()
                .filter_map(|&(px, py)| {
                    let (px, py) = (map(px, x, (left, right)), map(py?, y, (bottom, top)));
                    Some(format!("{px:.1},{py:.1}"))
                })
                .collect();
            if xy.is_empty() {
                continue;
            }
            let _ = writeln!(
                s,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\"/>",
                xy.join(" "),
                colour(i)
            );
            for p in &xy {
                let (cx, cy) = p.split_once(',').unwrap_or(("0", "0"));
                let _ = writeln!(
                    s,
                    "<circle cx=\"{cx}\" cy=\"{cy}\" r=\"2.5\" fill=\"{}\"/>",
                    colour(i)
                );
            }
        }
    }
    let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
    legend(&mut s, &names);
    s.push_str("</svg>\n");
    Some(s)
}

/// Grouped bars: one group per `groups` entry (label, one value per `bars` name), values in
/// 0..=1; `None` when there is no value.
pub fn bar_plot(
    title: &str,
    y_label: &str,
    bars: &[&str],
    groups: &[(String, Vec<Option<f64>>)],
) -> Option<String> {
    groups.iter().flat_map(|g| g.1.iter().flatten()).next()?;
    let mut s = frame(title, "", y_label);
    let no_x = XAxis {
        range: (0.0, 1.0),
        at: &[],
        label: &|_| String::new(),
    };
    ticks(&mut s, no_x, (0.0, 1.0), &|v| format!("{v:.2}"));
    let (left, right) = (MARGIN[0], WIDTH - MARGIN[1]);
    let (top, bottom) = (MARGIN[2], HEIGHT - MARGIN[3]);
    let slot = (right - left) / groups.len() as f64;
    let bar = slot * 0.8 / bars.len() as f64;
    for (g, (label, values)) in groups.iter().enumerate() {
        let x0 = left + slot * (g as f64 + 0.1);
        for (b, value) in values.iter().enumerate() {
            let Some(v) = value.filter(|v| v.is_finite()) else {
                continue;
            };
            let y = map(v.clamp(0.0, 1.0), (0.0, 1.0), (bottom, top));
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{y:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>",
                x0 + bar * b as f64,
                bar * 0.9,
                bottom - y,
                colour(b)
            );
        }
        let (lx, ly) = (left + slot * (g as f64 + 0.5), bottom + 14.0);
        let _ = writeln!(
            s,
            "<text x=\"{lx:.1}\" y=\"{ly}\" text-anchor=\"end\" \
             transform=\"rotate(-30 {lx:.1} {ly})\">{}</text>",
            escape(label)
        );
    }
    legend(&mut s, bars);
    s.push_str("</svg>\n");
    Some(s)
}

/// The report's plots (file name, caption, SVG) that have something to draw: the fit's
/// losses (`history` from fit.json), Table I's IoU and depth error over the number of new
/// views per method, Table II's precision and recall per method.
pub fn report_plots(
    history: &[crate::field::train::fit::StepLosses],
    report: &super::EvalReport,
) -> Vec<(&'static str, &'static str, String)> {
    let mut out = Vec::new();
    type Term = fn(&crate::field::train::fit::StepLosses) -> f32;
    let terms: [(&str, Term); 6] = [
        ("mask", |l| l.mask),
        ("normal", |l| l.normal),
        ("background", |l| l.background),
        ("consistency", |l| l.consistency),
        ("distortion", |l| l.distortion),
        ("contrastive", |l| l.contrastive),
    ];
    let losses: Vec<Series> = terms
        .iter()
        .map(|(name, term)| Series {
            name: (*name).into(),
            points: history
                .iter()
                .map(|l| (l.step as f64, Some(term(l) as f64)))
                .collect(),
        })
        .collect();
    if let Some(svg) = line_plot(
        "the fit's losses",
        ("step", false),
        "loss (log)",
        &losses,
        Scale::Log,
    ) {
        out.push(("losses.svg", "the fit's losses over its steps", svg));
    }
    let mut methods: Vec<&str> = Vec::new();
    for m in &report.table1_means {
        if !methods.contains(&m.method.as_str()) {
            methods.push(&m.method);
        }
    }
    let curve = |figure: fn(&super::Table1Row) -> f64| -> Vec<Series> {
        methods
            .iter()
            .map(|&method| Series {
                name: method.into(),
                points: report
                    .table1_means
                    .iter()
                    .filter(|m| m.method == method)
                    .map(|m| (m.views as f64, Some(figure(m)).filter(|v| v.is_finite())))
                    .collect(),
            })
            .collect()
    };
    type Figure = fn(&super::Table1Row) -> f64;
    let table1: [(&str, &str, &str, &str, Figure); 2] = [
        (
            "table1_iou.svg",
            "Table I: mask IoU against new views, per method",
            "Table I: mask IoU",
            "IoU (higher is better)",
            |m| m.mask_iou,
        ),
        (
            "table1_depth.svg",
            "Table I: depth L1 against new views, per method",
            "Table I: depth L1",
            "metres (lower is better)",
            |m| m.depth_l1_m,
        ),
    ];
    for (file, caption, title, y_label, figure) in table1 {
        let x_axis = ("new views", true);
        if let Some(svg) = line_plot(title, x_axis, y_label, &curve(figure), Scale::Linear) {
            out.push((file, caption, svg));
        }
    }
    let groups: Vec<(String, Vec<Option<f64>>)> = report
        .table2
        .iter()
        .map(|r| {
            let f = |v: Option<f32>| v.map(f64::from);
            (
                r.method.clone(),
                vec![f(r.precision), f(r.recall), f(r.mask_recall)],
            )
        })
        .collect();
    let bars = ["box precision", "box recall", "mask recall"];
    if let Some(svg) = bar_plot("Table II: instances", "score", &bars, &groups) {
        out.push((
            "table2.svg",
            "Table II: box precision, recall and mask recall per method",
            svg,
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(s: &str, what: &str) -> usize {
        s.matches(what).count()
    }

    #[test]
    fn a_gap_splits_the_curve_and_log_drops_what_it_cannot_draw() {
        let series = [
            Series {
                name: "mask".into(),
                points: vec![
                    (0.0, Some(1.0)),
                    (1.0, Some(0.5)),
                    (2.0, None),
                    (3.0, Some(0.1)),
                ],
            },
            Series {
                name: "normal & <more>".into(),
                points: vec![(0.0, Some(0.0)), (3.0, Some(0.2))],
            },
        ];
        let svg = line_plot("losses", ("step", false), "loss", &series, Scale::Log).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        // mask: two runs (the gap), normal: one (its 0 cannot be drawn on a log axis)
        assert_eq!(count(&svg, "<polyline"), 3, "{svg}");
        assert_eq!(count(&svg, "<circle"), 4);
        assert!(
            svg.contains("normal &amp; &lt;more&gt;"),
            "names are escaped"
        );
        let linear = line_plot("l", ("x", false), "y", &series, Scale::Linear).unwrap();
        assert_eq!(count(&linear, "<circle"), 5);
        let empty = [Series {
            name: "none".into(),
            points: vec![(0.0, None)],
        }];
        assert!(line_plot("l", ("x", true), "y", &empty, Scale::Linear).is_none());
    }

    #[test]
    fn bars_are_drawn_for_values_only_at_their_height() {
        let groups = vec![
            ("ingrid".to_string(), vec![Some(0.75), Some(0.5)]),
            ("mid".to_string(), vec![None, Some(1.0)]),
        ];
        let svg = bar_plot("Table II", "IoU", &["precision", "recall"], &groups).unwrap();
        // one background, one plot frame, two legend swatches, three bars
        assert_eq!(count(&svg, "<rect"), 1 + 1 + 2 + 3, "{svg}");
        let bottom = HEIGHT - MARGIN[3];
        let full = bottom - MARGIN[2];
        assert!(
            svg.contains(&format!("height=\"{:.1}\"", 0.75 * full)),
            "{svg}"
        );
        assert!(bar_plot("t", "y", &["p"], &[("a".into(), vec![None])]).is_none());
    }
}
