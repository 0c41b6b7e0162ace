//! Error against run time (`octofarm report`): a reference render, a sweep of
//! settings that trade error for time, and per setting the wall time, rays by
//! kind and the error against a reference, as CSV and Markdown, with the
//! Pareto front marked. Owns the sweep, the error metrics and the table
//! formats; must not parse flags, draw plots or print progress (the command
//! in `master/src/cmd_report.rs` does those).
//!
//! Errors are measured on the float linear image clamped to `[0, 1]` per
//! channel (what the 8-bit PNG quantises), over every channel of every pixel:
//! RMSE, PSNR = `20 log10(1 / RMSE)` dB, and the largest absolute difference.
//!
//! Two groups, each against its own reference:
//! - **antialiasing** (`spp`, `adaptive`): against the reference render
//!   (`--reference-spp` stratified samples, full depth, no cutoff);
//! - **ray tree** (`cutoff`, `max-depth`): against the 1-sample render with the
//!   full tree (no cutoff, the base depth), so that aliasing does not drown the
//!   error the tree cut makes;
//! - **oracle** ([`oracle_render`]): the same reference, for the render that
//!   throws away the [`ORACLE_FRACTIONS`] of secondary rays with the smallest
//!   actual contributions — a bound on every cutoff rule, not a setting.

use crate::counters::Counters;
use crate::error::Result;
use crate::render::{RenderSettings, Renderer};
use crate::sampling::AaMode;
use crate::scene::Scene;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

mod metrics;
pub use metrics::{ErrorStats, pareto_front};

/// Which reference a case is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// Antialiasing settings, against the high-spp reference.
    Antialiasing,
    /// Ray-tree settings (cutoff, depth), against the 1-spp full-tree render.
    RayTree,
    /// The contribution oracle (a bound on any cutoff rule, not a setting),
    /// against the 1-spp full-tree render; never on a Pareto front.
    Oracle,
}

impl Group {
    /// Short name, for tables.
    pub fn name(self) -> &'static str {
        match self {
            Group::Antialiasing => "aa",
            Group::RayTree => "tree",
            Group::Oracle => "oracle",
        }
    }
}

/// One setting of the sweep.
#[derive(Debug, Clone)]
pub struct Case {
    /// Label, e.g. `spp 16` or `cutoff 1e-2`.
    pub name: String,
    /// Which reference it is measured against.
    pub group: Group,
    /// The settings it renders with.
    pub settings: RenderSettings,
}

/// The reference settings: `spp` stratified samples on `base`, no cutoff.
pub fn reference_settings(base: &RenderSettings, spp: u32) -> RenderSettings {
    RenderSettings {
        spp,
        aa: AaMode::None,
        cutoff: 0.0,
        ..base.clone()
    }
}

/// The standard sweep over `base` (whose size, depth, ambient, accelerator
/// and threads it keeps): uniform 1/4/16 spp, adaptive at depth 3 with five
/// thresholds and at depths 1 and 2, cutoff 0 / 1e-3 / 1e-2 / 5e-2, max
/// depth 1/2/3/5/10 (and, in [`run`], the contribution oracle).
pub fn standard_cases(base: &RenderSettings) -> Vec<Case> {
    let one = RenderSettings {
        spp: 1,
        aa: AaMode::None,
        cutoff: 0.0,
        ..base.clone()
    };
    let mut cases = Vec::new();
    for spp in [1, 4, 16] {
        cases.push(Case {
            name: format!("spp {spp}"),
            group: Group::Antialiasing,
            settings: RenderSettings { spp, ..one.clone() },
        });
    }
    for (label, threshold) in [
        ("0.1", 0.1),
        ("0.05", 0.05),
        ("0.03", 0.03),
        ("0.02", 0.02),
        ("0.01", 0.01),
    ] {
        cases.push(Case {
            name: format!("adaptive d3 {label}"),
            group: Group::Antialiasing,
            settings: RenderSettings {
                aa: AaMode::Adaptive,
                aa_threshold: threshold,
                aa_max_depth: 3,
                ..one.clone()
            },
        });
    }
    for (depth, threshold) in [(1, 0.05), (2, 0.1), (2, 0.05), (2, 0.03)] {
        cases.push(Case {
            name: format!("adaptive d{depth} {threshold}"),
            group: Group::Antialiasing,
            settings: RenderSettings {
                aa: AaMode::Adaptive,
                aa_threshold: threshold,
                aa_max_depth: depth,
                ..one.clone()
            },
        });
    }
    for (label, cutoff) in [("0", 0.0), ("1e-3", 1e-3), ("1e-2", 1e-2), ("5e-2", 5e-2)] {
        cases.push(Case {
            name: format!("cutoff {label}"),
            group: Group::RayTree,
            settings: RenderSettings {
                cutoff,
                ..one.clone()
            },
        });
    }
    for depth in [1, 2, 3, 5, 10] {
        cases.push(Case {
            name: format!("max-depth {depth}"),
            group: Group::RayTree,
            settings: RenderSettings {
                max_depth: depth,
                ..one.clone()
            },
        });
    }
    cases
}

/// A finished render: its pixels, counters and wall time.
#[derive(Debug, Clone)]
pub struct Timed {
    /// Linear RGB, row-major.
    pub pixels: Vec<[f32; 3]>,
    /// Counters.
    pub counters: Counters,
    /// Wall time of rendering the rows (the accelerator build excluded),
    /// the best of the repeats.
    pub time: Duration,
}

/// Render `scene` with `settings` in a pool of `threads` threads, `repeat`
/// times, keeping the fastest time (the pixels are the same every time).
pub fn render_timed(
    scene: &Scene,
    settings: &RenderSettings,
    threads: usize,
    repeat: u32,
) -> Result<Timed> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let renderer = pool.install(|| Renderer::new(scene.clone(), settings))?;
    let mut best: Option<Timed> = None;
    for _ in 0..repeat.max(1) {
        let started = Instant::now();
        let block = pool.install(|| renderer.render_rows(0..renderer.height()));
        let time = started.elapsed();
        if best.as_ref().is_none_or(|b| time < b.time) {
            best = Some(Timed {
                pixels: block.pixels,
                counters: block.counters,
                time,
            });
        }
    }
    Ok(best.expect("at least one repeat"))
}

/// Fractions of the secondary rays the contribution oracle throws away in
/// the standard report (the cutoff goal asks for 30 % fewer).
pub const ORACLE_FRACTIONS: &[f64] = &[0.3];

/// The contribution oracle on `settings`: the smallest floor at which it
/// throws away at least `fraction` of the secondary rays the full tree casts
/// (bisection on a log scale), and that render.
pub fn oracle_render(
    scene: &Scene,
    settings: &RenderSettings,
    fraction: f64,
    threads: usize,
) -> Result<(f64, Timed)> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let mut renderer = pool.install(|| Renderer::new(scene.clone(), settings))?;
    let mut render = |floor: f64| {
        renderer.set_oracle(floor);
        let started = Instant::now();
        let block = pool.install(|| renderer.render_rows(0..renderer.height()));
        Timed {
            pixels: block.pixels,
            counters: block.counters,
            time: started.elapsed(),
        }
    };
    let secondary = |c: &Counters| c.rays_reflected + c.rays_refracted + c.rays_total_internal;
    let full = secondary(&render(0.0).counters) as f64;
    let target = ((1.0 - fraction) * full).floor() as u64;
    // 1. Bracket: at 1e-12 (almost) nothing goes, at 10 everything does.
    let (mut lo, mut hi) = (1e-12f64, 10.0f64);
    let mut best = render(hi);
    // 2. Bisect the exponent; keep the lowest floor that reaches the target.
    for _ in 0..40 {
        let mid = (lo * hi).sqrt();
        let t = render(mid);
        if secondary(&t.counters) <= target {
            (hi, best) = (mid, t);
        } else {
            lo = mid;
        }
        if hi / lo < 1.001 {
            break;
        }
    }
    Ok((hi, best))
}

/// One row of the report.
#[derive(Debug, Clone)]
pub struct Row {
    /// The case label.
    pub name: String,
    /// Its group.
    pub group: Group,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Counters of the render.
    pub counters: Counters,
    /// Error against the group's reference.
    pub error: ErrorStats,
    /// On the Pareto front of its group (no other case is both faster and more accurate).
    pub pareto: bool,
}

impl Row {
    /// The row of `case`, rendered as `timed`, measured against `reference`.
    pub fn new(case: &Case, timed: &Timed, reference: &[[f32; 3]]) -> Row {
        Row {
            name: case.name.clone(),
            group: case.group,
            seconds: timed.time.as_secs_f64(),
            counters: timed.counters.clone(),
            error: ErrorStats::between(&timed.pixels, reference),
            pareto: false,
        }
    }

    /// Secondary rays: reflected, refracted and totally reflected.
    pub fn secondary(&self) -> u64 {
        let c = &self.counters;
        c.rays_reflected + c.rays_refracted + c.rays_total_internal
    }
}

/// Mark the Pareto front (time against RMSE) within each group.
pub fn mark_pareto(rows: &mut [Row]) {
    for group in [Group::Antialiasing, Group::RayTree] {
        let idx: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].group == group)
            .collect();
        let pts: Vec<(f64, f64)> = idx
            .iter()
            .map(|&i| (rows[i].seconds, rows[i].error.rmse))
            .collect();
        for (k, on) in pareto_front(&pts).into_iter().enumerate() {
            rows[idx[k]].pareto = on;
        }
    }
}

/// The rows as CSV (header line first).
pub fn to_csv(rows: &[Row]) -> String {
    let mut out = String::from(
        "case,group,seconds,rays_primary,rays_shadow,rays_reflected,rays_refracted,rays_total_internal,rays_secondary,rays_all,aa_squares_split,rmse,psnr_db,max_error,pareto\n",
    );
    for r in rows {
        let c = &r.counters;
        let _ = writeln!(
            out,
            "{},{},{:.4},{},{},{},{},{},{},{},{},{:.6e},{:.2},{:.6},{}",
            r.name,
            r.group.name(),
            r.seconds,
            c.rays_primary,
            c.rays_shadow,
            c.rays_reflected,
            c.rays_refracted,
            c.rays_total_internal,
            r.secondary(),
            c.rays(),
            c.aa_squares_split,
            r.error.rmse,
            r.error.psnr(),
            r.error.max,
            r.pareto
        );
    }
    out
}

/// The rows as a Markdown table (rays in thousands).
pub fn to_markdown(rows: &[Row]) -> String {
    let mut out = String::from(
        "| case | against | time (s) | primary (k) | shadow (k) | secondary (k) | all rays (k) | RMSE | PSNR (dB) | max err | Pareto |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|:-:|\n",
    );
    for r in rows {
        let c = &r.counters;
        let k = |v: u64| format!("{:.0}", v as f64 / 1000.0);
        let against = match r.group {
            Group::Antialiasing => "reference",
            Group::RayTree | Group::Oracle => "1 spp, full tree",
        };
        let psnr = r.error.psnr();
        let psnr = if psnr.is_finite() {
            format!("{psnr:.1}")
        } else {
            "inf".into()
        };
        let _ = writeln!(
            out,
            "| {} | {against} | {:.3} | {} | {} | {} | {} | {:.2e} | {psnr} | {:.3} | {} |",
            r.name,
            r.seconds,
            k(c.rays_primary),
            k(c.rays_shadow),
            k(r.secondary()),
            k(c.rays()),
            r.error.rmse,
            r.error.max,
            if r.pareto { "*" } else { "" }
        );
    }
    out
}

/// A one-line description of `s` (what the report prints for its reference).
pub fn describe(s: &RenderSettings) -> String {
    let aa = match s.aa {
        AaMode::None => format!("spp {} (stratified)", s.spp),
        AaMode::Adaptive => format!(
            "adaptive, threshold {}, depth {}",
            s.aa_threshold, s.aa_max_depth
        ),
    };
    format!(
        "{aa}, max depth {}, cutoff {}, ambient {}, accel {}",
        s.max_depth, s.cutoff, s.ambient, s.accel
    )
}

/// A whole report of one scene.
#[derive(Debug, Clone)]
pub struct Report {
    /// The scene's file name.
    pub scene: String,
    /// Image size.
    pub size: (u32, u32),
    /// Render threads used for every timing.
    pub threads: usize,
    /// What the reference rendered with.
    pub reference: RenderSettings,
    /// Its wall time in seconds.
    pub reference_seconds: f64,
    /// One row per case, in sweep order.
    pub rows: Vec<Row>,
}

/// How many times [`run`] calls `progress` for `cases` and `repeat` rounds:
/// the reference, each case once a round, and each oracle fraction when a
/// case is in the ray-tree group.
pub fn progress_steps(cases: &[Case], repeat: u32) -> u64 {
    let oracles = if cases.iter().any(|c| c.group == Group::RayTree) {
        ORACLE_FRACTIONS.len()
    } else {
        0
    };
    (1 + cases.len() * repeat.max(1) as usize + oracles) as u64
}

/// Render the reference and every case of `cases` on `scene`, measuring each
/// against its group's reference (the tree reference is the case named
/// `cutoff 0`, or the first tree case). With `repeat` > 1 the cases are
/// rendered in `repeat` rounds, every case once a round, and each keeps its
/// fastest time: a slow spell of a shared machine then falls on every case
/// alike instead of on the few that happened to run in it (the pixels and
/// counters are the same in every round). `progress(label)` is called
/// before each render ([`progress_steps`] times in all).
pub fn run(
    scene: &Scene,
    reference: &RenderSettings,
    cases: &[Case],
    threads: usize,
    repeat: u32,
    mut progress: impl FnMut(&str),
) -> Result<Report> {
    progress("reference");
    let reference_render = render_timed(scene, reference, threads, 1)?;
    let mut timed: Vec<Timed> = Vec::with_capacity(cases.len());
    for round in 0..repeat.max(1) {
        for (k, case) in cases.iter().enumerate() {
            progress(&case.name);
            let t = render_timed(scene, &case.settings, threads, 1)?;
            match timed.get_mut(k) {
                None => timed.push(t),
                Some(best) => {
                    debug_assert_eq!(best.counters, t.counters, "round {round}: {}", case.name);
                    best.time = best.time.min(t.time);
                }
            }
        }
    }
    let tree_ref = cases
        .iter()
        .position(|c| c.name == "cutoff 0")
        .or_else(|| cases.iter().position(|c| c.group == Group::RayTree));
    let mut rows: Vec<Row> = cases
        .iter()
        .zip(&timed)
        .map(|(case, t)| {
            let against = match (case.group, tree_ref) {
                (Group::RayTree, Some(k)) => &timed[k].pixels,
                _ => &reference_render.pixels,
            };
            Row::new(case, t, against)
        })
        .collect();
    if let Some(k) = tree_ref {
        for &fraction in ORACLE_FRACTIONS {
            progress(&format!("oracle {:.0} %", fraction * 100.0));
            let (floor, t) = oracle_render(scene, &cases[k].settings, fraction, threads)?;
            let case = Case {
                name: format!("oracle -{:.0} % (floor {floor:.1e})", fraction * 100.0),
                group: Group::Oracle,
                settings: cases[k].settings.clone(),
            };
            rows.push(Row::new(&case, &t, &timed[k].pixels));
        }
    }
    mark_pareto(&mut rows);
    let probe = Renderer::new(scene.clone(), reference)?;
    Ok(Report {
        scene: scene.name.clone(),
        size: (probe.width(), probe.height()),
        threads,
        reference: reference.clone(),
        reference_seconds: reference_render.time.as_secs_f64(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nff;

    /// A sphere in front of a mirror ground: edges to antialias, a ray tree to cut.
    const SCENE: &str = "v\nfrom 0 1 6\nat 0 0.5 0\nup 0 1 0\nangle 35\nhither 0.01\nresolution 32 32\nb 0.1 0.2 0.3\nl 4 6 5\nl -4 3 6\nf 1 0.2 0.1 0.7 0.3 20 0 1\ns 0 0.8 0 0.8\nf 0.3 0.9 0.3 0.6 0.5 40 0 1\np 4\n-3 0 -3\n3 0 -3\n3 0 3\n-3 0 3\n";

    #[test]
    fn rmse_falls_as_spp_rises() {
        // Proves: more stratified samples land nearer a 64-spp reference.
        let scene = nff::parse_str(SCENE, "aa.nff").unwrap();
        let base = RenderSettings::default();
        let reference = render_timed(&scene, &reference_settings(&base, 64), 2, 1).unwrap();
        let rmse = |spp| {
            let s = RenderSettings {
                spp,
                ..base.clone()
            };
            ErrorStats::between(
                &render_timed(&scene, &s, 2, 1).unwrap().pixels,
                &reference.pixels,
            )
            .rmse
        };
        let (e1, e4, e16) = (rmse(1), rmse(4), rmse(16));
        assert!(e1 > e4 && e4 > e16, "{e1} {e4} {e16}");
        let adaptive = RenderSettings {
            aa: AaMode::Adaptive,
            aa_threshold: 0.02,
            ..base.clone()
        };
        let ea = ErrorStats::between(
            &render_timed(&scene, &adaptive, 2, 1).unwrap().pixels,
            &reference.pixels,
        )
        .rmse;
        assert!(ea < e1, "adaptive {ea} vs 1 spp {e1}");
        // Proves: a lower adaptive threshold traces more rays and lands nearer.
        let adaptive = |t: f64| {
            let s = RenderSettings {
                aa: AaMode::Adaptive,
                aa_threshold: t,
                ..base.clone()
            };
            let r = render_timed(&scene, &s, 2, 1).unwrap();
            let e = ErrorStats::between(&r.pixels, &reference.pixels).rmse;
            (e, r.counters.rays_primary)
        };
        let (a, b, c) = (adaptive(0.3), adaptive(0.05), adaptive(0.005));
        assert!(a.0 > b.0 && b.0 > c.0, "rmse {a:?} {b:?} {c:?}");
        assert!(a.1 < b.1 && b.1 < c.1, "rays {a:?} {b:?} {c:?}");
    }

    #[test]
    fn the_sweep_reports_every_case_and_a_front() {
        // Proves: the report runs end to end and marks a non-empty front per group.
        let scene = nff::parse_str(SCENE, "aa.nff").unwrap();
        let base = RenderSettings {
            width: Some(12),
            height: Some(12),
            ..RenderSettings::default()
        };
        let cases = standard_cases(&base);
        let mut labels = Vec::new();
        let report = run(&scene, &reference_settings(&base, 16), &cases, 1, 1, |l| {
            labels.push(l.to_string())
        })
        .unwrap();
        assert_eq!(labels.len() as u64, progress_steps(&cases, 1));
        assert_eq!(report.rows.len(), cases.len() + ORACLE_FRACTIONS.len());
        let cut0 = report.rows.iter().find(|r| r.name == "cutoff 0").unwrap();
        assert_eq!(cut0.error.rmse, 0.0);
        assert!(
            report
                .rows
                .iter()
                .any(|r| r.pareto && r.group == Group::RayTree)
        );
        assert!(
            report
                .rows
                .iter()
                .any(|r| r.pareto && r.group == Group::Antialiasing)
        );
        let n = report.rows.len();
        assert_eq!(to_csv(&report.rows).lines().count(), n + 1);
        assert_eq!(to_markdown(&report.rows).lines().count(), n + 2);
    }

    #[test]
    fn repeats_render_every_case_once_a_round_and_change_no_row_but_its_time() {
        // Proves: `--repeat` interleaves the cases (round by round, so a slow
        // spell of the machine cannot fall on one case alone), calls
        // `progress` as often as `progress_steps` says, and leaves every
        // pixel-derived figure and counter as a single round gives them.
        let scene = nff::parse_str(SCENE, "aa.nff").unwrap();
        let base = RenderSettings {
            width: Some(10),
            height: Some(10),
            ..RenderSettings::default()
        };
        // Two antialiasing cases and two ray-tree ones (the oracle too).
        let all = standard_cases(&base);
        let aa = all
            .iter()
            .filter(|c| c.group == Group::Antialiasing)
            .take(2);
        let tree = all.iter().filter(|c| c.group == Group::RayTree).take(2);
        let cases: Vec<Case> = aa.chain(tree).cloned().collect();
        assert_eq!(cases.len(), 4);
        let reference = reference_settings(&base, 16);
        let once = run(&scene, &reference, &cases, 1, 1, |_| {}).unwrap();
        let mut labels = Vec::new();
        let thrice = run(&scene, &reference, &cases, 1, 3, |l| {
            labels.push(l.to_string())
        })
        .unwrap();
        assert_eq!(labels.len() as u64, progress_steps(&cases, 3));
        let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
        for round in 0..3 {
            let at = 1 + round * cases.len();
            assert_eq!(
                labels[at..at + cases.len()],
                names[..],
                "round {round}: {labels:?}"
            );
        }
        assert_eq!(once.rows.len(), thrice.rows.len());
        for (a, b) in once.rows.iter().zip(&thrice.rows) {
            assert_eq!((&a.name, &a.counters), (&b.name, &b.counters));
            assert_eq!(a.error.rmse.to_bits(), b.error.rmse.to_bits(), "{}", a.name);
            assert_eq!(a.error.max.to_bits(), b.error.max.to_bits(), "{}", a.name);
        }
    }
}
