//! `--stats` and `--stats-json` output of a render: counters in the thesis'
//! terms, timings, and what the accelerator built. Owns formatting; must not render.

use octofarm_shared::Counters;
use serde_json::json;
use std::time::Duration;

/// What a finished render reports.
pub struct RenderReport<'a> {
    /// Scene file.
    pub scene: &'a str,
    /// Accelerator that was built.
    pub accel: &'a str,
    /// Image size.
    pub size: (u32, u32),
    /// Render threads.
    pub threads: usize,
    /// Scene load time.
    pub parse: Duration,
    /// Accelerator build time.
    pub build: Duration,
    /// Render time.
    pub render: Duration,
    /// Merged counters.
    pub counters: &'a Counters,
    /// Accelerator build statistics (name, value).
    pub build_stats: Vec<(&'static str, String)>,
    /// What the render left out (the scene plan), one line each.
    pub left_out: &'a [String],
}

impl RenderReport<'_> {
    /// The human-readable table `--stats` prints.
    pub fn table(&self) -> String {
        let c = self.counters;
        let mut out = String::new();
        let mut row = |k: &str, v: String| out.push_str(&format!("  {k:<34} {v:>16}\n"));
        row("scene", self.scene.to_string());
        row("accelerator", self.accel.to_string());
        row("image", format!("{}x{}", self.size.0, self.size.1));
        row("threads", self.threads.to_string());
        row("parse time (s)", format!("{:.3}", self.parse.as_secs_f64()));
        row("build time (s)", format!("{:.3}", self.build.as_secs_f64()));
        row(
            "render time (s)",
            format!("{:.3}", self.render.as_secs_f64()),
        );
        for (k, v) in &self.build_stats {
            row(k, v.clone());
        }
        if self.left_out.is_empty() {
            out.push_str("  left out: nothing\n");
        } else {
            out.push_str("  left out:\n");
            for l in self.left_out {
                out.push_str(&format!("    - {l}\n"));
            }
        }
        let mut row = |k: &str, v: String| out.push_str(&format!("  {k:<34} {v:>16}\n"));
        row("rays, all kinds", c.rays().to_string());
        row("object intersection tests", c.object_tests().to_string());
        for (k, v) in c.to_pairs() {
            row(k, v.to_string());
        }
        out
    }

    /// The JSON object `--stats-json` writes.
    pub fn json(&self) -> serde_json::Value {
        let counters: serde_json::Map<String, serde_json::Value> = self
            .counters
            .to_pairs()
            .into_iter()
            .map(|(k, v)| (k.to_string(), json!(v)))
            .collect();
        let build: serde_json::Map<String, serde_json::Value> = self
            .build_stats
            .iter()
            .map(|(k, v)| (k.to_string(), json!(v)))
            .collect();
        json!({
            "scene": self.scene,
            "accel": self.accel,
            "width": self.size.0,
            "height": self.size.1,
            "threads": self.threads,
            "parse_s": self.parse.as_secs_f64(),
            "build_s": self.build.as_secs_f64(),
            "render_s": self.render.as_secs_f64(),
            "rays": self.counters.rays(),
            "object_tests": self.counters.object_tests(),
            "counters": counters,
            "build_stats": build,
            "left_out": self.left_out,
        })
    }
}
