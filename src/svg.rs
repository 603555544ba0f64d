//! The picture a user looks at to trust or debug a plan: the paper's Fig. 2
//! (e)–(i) for one cloud, in the object frame.
//!
//! Left panel, XOY: projected points (grey), the contour (blue), each scan
//! line (green where graspable, red where too wide), evaluated windows
//! (faded), the chosen window with both fitted side lines and δ. Right panel,
//! XOZ: the same points seen along Y, with the chosen window's points and the
//! mean boundary depths Z1 and Z2.

use std::fmt::Write;

use crate::planner::balance::Verdict;
use crate::planner::{Outcome, Plan, PlannerConfig, Trace};

const PANEL: f64 = 420.0;
const MARGIN: f64 = 40.0;
const HEADER: f64 = 96.0;

struct Frame {
    scale: f64,
    ox: f64,
    oy: f64,
    cx: f64,
    cy: f64,
}

impl Frame {
    /// Fits the box `[lo, hi]` (metres) into a square panel at (ox, oy).
    fn fit(lo: [f64; 2], hi: [f64; 2], ox: f64, oy: f64) -> Self {
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3) * 1.15;
        Self {
            scale: PANEL / span,
            ox,
            oy,
            cx: (lo[0] + hi[0]) / 2.0,
            cy: (lo[1] + hi[1]) / 2.0,
        }
    }
    fn x(&self, v: f64) -> f64 {
        self.ox + PANEL / 2.0 + (v - self.cx) * self.scale
    }
    /// SVG y grows downwards; object y (or z) grows upwards.
    fn y(&self, v: f64) -> f64 {
        self.oy + PANEL / 2.0 - (v - self.cy) * self.scale
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Renders `plan` and its `trace` as an SVG document.
pub fn render(plan: &Plan, trace: &Trace, config: &PlannerConfig, source: &str) -> String {
    let width = 2.0 * PANEL + 3.0 * MARGIN;
    let height = HEADER + PANEL + 2.0 * MARGIN;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{MARGIN}" y="22" font-size="15" font-weight="bold">{} — {}</text>"#,
        esc(source),
        plan.outcome.name()
    );
    let mut line_y = 40.0;
    for chunk in wrap(&plan.reason, 130) {
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN}" y="{line_y}">{}</text>"#,
            esc(&chunk)
        );
        line_y += 15.0;
    }
    if let Outcome::Grasp { grasp, .. } = &plan.outcome {
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN}" y="{line_y}">δ = {:.4} rad, |Z1 − Z2| = {:.4} m, opening {:.3} m (object {:.3} m)</text>"#,
            grasp.delta_rad, grasp.z_diff_m, grasp.opening_m, grasp.object_width_m
        );
    }
    if trace.projected.is_empty() {
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN}" y="{}">no object points to draw</text>"#,
            HEADER + 40.0
        );
        s.push_str("</svg>\n");
        return s;
    }

    // XOY panel.
    let (lo, hi) = bounds(trace.projected.iter().copied());
    let f = Frame::fit(lo, hi, MARGIN, HEADER + MARGIN);
    panel_frame(
        &mut s,
        MARGIN,
        HEADER + MARGIN,
        "XOY (object frame): contour, graspable rows, force balance",
        "x",
        "y",
    );
    for p in &trace.projected {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="1.1" fill="#999"/>"##,
            f.x(p[0]),
            f.y(p[1])
        );
    }
    if let (Some(contour), Some(zone)) = (&trace.contour, &trace.zone) {
        for (row, ok) in contour.rows.iter().zip(&zone.graspable) {
            let colour = if *ok { "#2a2" } else { "#d44" };
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="0.8" opacity="0.6"/>"#,
                f.x(row.left),
                f.y(row.y),
                f.x(row.right),
                f.y(row.y)
            );
        }
        let pts: Vec<String> = contour
            .polygon()
            .iter()
            .map(|p| format!("{:.1},{:.1}", f.x(p[0]), f.y(p[1])))
            .collect();
        let _ = writeln!(
            s,
            r##"<polygon points="{}" fill="none" stroke="#27c" stroke-width="1.5"/>"##,
            pts.join(" ")
        );
        for (k, e) in trace.evaluated.iter().enumerate() {
            let chosen = trace.chosen == Some(k);
            let rows = &contour.rows[e.window.rows.clone()];
            let (y0, y1) = (rows[0].y, rows[rows.len() - 1].y);
            let x0 = rows.iter().map(|r| r.left).fold(f64::INFINITY, f64::min);
            let x1 = rows
                .iter()
                .map(|r| r.right)
                .fold(f64::NEG_INFINITY, f64::max);
            let (stroke, opacity, w) = match (&e.verdict, chosen) {
                (_, true) => ("#e80", 1.0, 2.0),
                (Verdict::Accepted, false) => ("#e80", 0.35, 1.0),
                _ => ("#888", 0.25, 1.0),
            };
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="{stroke}" stroke-width="{w}" opacity="{opacity}"/>"#,
                f.x(x0) - 3.0,
                f.y(y1),
                f.x(x1) - f.x(x0) + 6.0,
                f.y(y0) - f.y(y1)
            );
            if chosen {
                for line in [&e.window.left, &e.window.right] {
                    let _ = writeln!(
                        s,
                        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#c00" stroke-width="2"/>"##,
                        f.x(line.x_at(y0)),
                        f.y(y0),
                        f.x(line.x_at(y1)),
                        f.y(y1)
                    );
                }
                let _ = writeln!(
                    s,
                    r##"<text x="{:.1}" y="{:.1}" fill="#c00">δ = {:.4} rad</text>"##,
                    f.x(x1) + 8.0,
                    f.y((y0 + y1) / 2.0),
                    e.window.delta_rad
                );
            }
        }
    }
    scale_bar(&mut s, &f, MARGIN, HEADER + MARGIN + PANEL - 8.0);

    // XOZ panel: points seen along Y.
    let ox = 2.0 * MARGIN + PANEL;
    panel_frame(
        &mut s,
        ox,
        HEADER + MARGIN,
        "XOZ (object frame, sensor up): boundary depths Z1, Z2",
        "x",
        "z",
    );
    if let Some(contour) = &trace.contour {
        let chosen = trace
            .chosen
            .map(|k| &trace.evaluated[k])
            .or(trace.evaluated.first());
        let xz: Vec<([f64; 2], bool)> = trace
            .projected
            .iter()
            .zip(trace_points_z(trace))
            .map(|(p, z)| {
                let inside = chosen.is_some_and(|e| {
                    contour
                        .row_index(p[1])
                        .is_some_and(|n| e.window.rows.contains(&n))
                });
                ([p[0], z], inside)
            })
            .collect();
        let (lo, hi) = bounds(xz.iter().map(|q| q.0));
        let g = Frame::fit(lo, hi, ox, HEADER + MARGIN);
        for (q, inside) in &xz {
            let (fill, r) = if *inside {
                ("#e80", 1.6)
            } else {
                ("#bbb", 1.0)
            };
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="{r}" fill="{fill}"/>"#,
                g.x(q[0]),
                g.y(q[1])
            );
        }
        if let Some(e) = chosen {
            if let Some(x) = e.xoz {
                let rows = &contour.rows[e.window.rows.clone()];
                let xl = rows.iter().map(|r| r.left).fold(f64::INFINITY, f64::min);
                let xr = rows
                    .iter()
                    .map(|r| r.right)
                    .fold(f64::NEG_INFINITY, f64::max);
                for (xx, z, name) in [(xl, x.z1_m, "Z1"), (xr, x.z2_m, "Z2")] {
                    let _ = writeln!(
                        s,
                        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#c00" stroke-width="2"/><text x="{:.1}" y="{:.1}" fill="#c00">{name} = {:+.4}</text>"##,
                        g.x(xx) - 12.0,
                        g.y(z),
                        g.x(xx) + 12.0,
                        g.y(z),
                        g.x(xx) - 30.0,
                        g.y(z) - 6.0,
                        z
                    );
                }
                let pass = x.z_diff_m < config.search.z_diff_max_m;
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{:.1}">|Z1 − Z2| = {:.4} m {} Z_max {:.4} m</text>"#,
                    ox + 8.0,
                    HEADER + MARGIN + 30.0,
                    x.z_diff_m,
                    if pass { "&lt;" } else { "≥" },
                    config.search.z_diff_max_m
                );
            }
        }
        scale_bar(&mut s, &g, ox, HEADER + MARGIN + PANEL - 8.0);
    }
    s.push_str("</svg>\n");
    s
}

fn trace_points_z(trace: &Trace) -> impl Iterator<Item = f64> + '_ {
    trace.projected_z.iter().copied()
}

fn bounds(points: impl Iterator<Item = [f64; 2]>) -> ([f64; 2], [f64; 2]) {
    points.fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

fn panel_frame(s: &mut String, ox: f64, oy: f64, title: &str, xa: &str, ya: &str) {
    let _ = writeln!(
        s,
        r##"<rect x="{ox}" y="{oy}" width="{PANEL}" height="{PANEL}" fill="none" stroke="#ccc"/>"##
    );
    let _ = writeln!(
        s,
        r#"<text x="{ox}" y="{}" font-weight="bold">{}</text>"#,
        oy - 8.0,
        esc(title)
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" fill="#666">{xa} →</text>"##,
        ox + PANEL - 30.0,
        oy + PANEL + 14.0
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" fill="#666">{ya} ↑</text>"##,
        ox - 28.0,
        oy + 12.0
    );
}

fn scale_bar(s: &mut String, f: &Frame, ox: f64, y: f64) {
    let px = 0.05 * f.scale;
    let _ = writeln!(
        s,
        r##"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="#333" stroke-width="2"/><text x="{}" y="{}" fill="#333">5 cm</text>"##,
        ox + 10.0,
        ox + 10.0 + px,
        ox + 10.0,
        y - 5.0
    );
}

fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let last = lines.last_mut().expect("lines is never empty");
        if !last.is_empty() && last.chars().count() + word.chars().count() + 1 > width {
            lines.push(word.to_string());
        } else {
            if !last.is_empty() {
                last.push(' ');
            }
            last.push_str(word);
        }
    }
    lines
}
