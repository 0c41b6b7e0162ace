//! Per-row render costs: measured here (one render thread, row by row), read from and
//! written to JSON, resampled to another image size.
//!
//! Owns: the cost file format. Must not touch: the scheduler or the network model.
//!
//! The file: `{"scene": "...", "width": 512, "height": 512, "row_step": 1,
//! "threads": 1, "rows_s": [0.0123, ...], "lz4_bytes": [1843, ...]}` — one render time in
//! seconds per row, and (optional; older files lack it) the size in bytes of that row's
//! pixels as the workers send them by default (8-bit RGB in one LZ4 block).

use octofarm_proto::convert::encode_pixels;
use octofarm_shared::{RenderSettings, Renderer, nff};
use std::path::Path;
use std::time::Instant;

/// Render cost of every row of one image, in seconds on one thread.
#[derive(Debug, Clone, PartialEq)]
pub struct RowCosts {
    /// Scene name.
    pub scene: String,
    /// Image width the costs were measured at.
    pub width: u32,
    /// Image height (= `rows.len()`).
    pub height: u32,
    /// Seconds per row.
    pub rows: Vec<f64>,
    /// Bytes of each row's result as 8-bit RGB in one LZ4 block (`None`: not measured).
    pub lz4_bytes: Option<Vec<f64>>,
}

impl RowCosts {
    /// T(1): the sum of the row costs.
    pub fn total(&self) -> f64 {
        self.rows.iter().sum()
    }

    /// The costs at another size, per pixel preserved: new row `y` is old row
    /// `y * h / h'` (nearest), scaled by `w' / w` (each new pixel costs what the old pixel
    /// it falls in cost). A 4x larger image therefore costs 16x; ray coherence is ignored.
    pub fn resample(&self, width: u32, height: u32) -> RowCosts {
        let scale = f64::from(width) / f64::from(self.width);
        let pick = |v: &[f64]| -> Vec<f64> {
            (0..height)
                .map(|y| {
                    let src = (u64::from(y) * u64::from(self.height) / u64::from(height)) as usize;
                    v[src.min(v.len() - 1)] * scale
                })
                .collect()
        };
        RowCosts {
            scene: self.scene.clone(),
            width,
            height,
            rows: pick(&self.rows),
            // A wider row of the same content compresses about as well per pixel.
            lz4_bytes: self.lz4_bytes.as_deref().map(pick),
        }
    }

    /// Render `scene` at `width x height` on one thread and time every `row_step`-th row
    /// (the rows between take the cost of the measured row above them).
    pub fn measure(
        scene: &Path,
        settings: &RenderSettings,
        width: u32,
        height: u32,
        row_step: u32,
    ) -> Result<RowCosts, String> {
        let parsed = nff::load(scene).map_err(|e| e.to_string())?;
        let mut settings = settings.clone();
        settings.width = Some(width);
        settings.height = Some(height);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .map_err(|e| e.to_string())?;
        let renderer = pool
            .install(|| Renderer::new(parsed, &settings))
            .map_err(|e| e.to_string())?;
        let step = row_step.max(1);
        let mut rows = vec![0.0; height as usize];
        let mut lz4 = vec![0.0; height as usize];
        pool.install(|| {
            // Warm up caches and the allocator on the first row.
            let _ = renderer.render_rows(0..1);
            for y in (0..height).step_by(step as usize) {
                let t = Instant::now();
                let block = renderer.render_rows(y..y + 1);
                let s = t.elapsed().as_secs_f64();
                let (_, packed) =
                    encode_pixels(&block.pixels, octofarm_proto::v1::PixelEncoding::Rgb8Lz4);
                for r in y..(y + step).min(height) {
                    rows[r as usize] = s;
                    lz4[r as usize] = packed.len() as f64;
                }
            }
        });
        Ok(RowCosts {
            scene: scene.display().to_string(),
            width,
            height,
            rows,
            lz4_bytes: Some(lz4),
        })
    }

    /// As JSON (see the module doc).
    pub fn to_json(&self) -> String {
        serde_json::json!({
            "scene": self.scene,
            "width": self.width,
            "height": self.height,
            "threads": 1,
            "rows_s": self.rows,
            "lz4_bytes": self.lz4_bytes,
        })
        .to_string()
    }

    /// From JSON (see the module doc).
    pub fn from_json(text: &str) -> Result<RowCosts, String> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
        let num = |k: &str| {
            v[k].as_u64()
                .filter(|&n| n > 0 && n <= u64::from(u32::MAX))
                .map(|n| n as u32)
                .ok_or_else(|| format!("cost file: `{k}` missing or not a positive integer"))
        };
        let rows: Vec<f64> = v["rows_s"]
            .as_array()
            .ok_or("cost file: `rows_s` missing")?
            .iter()
            .map(|x| x.as_f64().filter(|s| s.is_finite() && *s >= 0.0))
            .collect::<Option<_>>()
            .ok_or("cost file: `rows_s` must hold non-negative numbers")?;
        let (width, height) = (num("width")?, num("height")?);
        if rows.len() != height as usize {
            return Err(format!(
                "cost file: {} row costs for height {height}",
                rows.len()
            ));
        }
        let lz4_bytes = match &v["lz4_bytes"] {
            serde_json::Value::Null => None,
            b => {
                let b: Vec<f64> = b
                    .as_array()
                    .ok_or("cost file: `lz4_bytes` must be a list")?
                    .iter()
                    .map(|x| x.as_f64().filter(|s| s.is_finite() && *s >= 0.0))
                    .collect::<Option<_>>()
                    .ok_or("cost file: `lz4_bytes` must hold non-negative numbers")?;
                if b.len() != height as usize {
                    return Err(format!(
                        "cost file: {} row sizes for height {height}",
                        b.len()
                    ));
                }
                Some(b)
            }
        };
        Ok(RowCosts {
            scene: v["scene"].as_str().unwrap_or("scene").to_string(),
            width,
            height,
            rows,
            lz4_bytes,
        })
    }

    /// Read a cost file.
    pub fn load(path: &Path) -> Result<RowCosts, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        RowCosts::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trips_and_resampling_keeps_per_pixel_cost() {
        // Proves: the file format round-trips, and a 2x2 upscale costs 4x in total.
        let c = RowCosts {
            scene: "s".into(),
            width: 4,
            height: 2,
            rows: vec![1.0, 3.0],
            lz4_bytes: Some(vec![10.0, 30.0]),
        };
        assert_eq!(RowCosts::from_json(&c.to_json()).unwrap(), c);
        let big = c.resample(8, 4);
        assert_eq!(big.rows, vec![2.0, 2.0, 6.0, 6.0]);
        assert_eq!(big.lz4_bytes, Some(vec![20.0, 20.0, 60.0, 60.0]));
        let old = RowCosts::from_json(r#"{"width":4,"height":2,"rows_s":[1,2]}"#).unwrap();
        assert_eq!(old.lz4_bytes, None);
        assert!(
            RowCosts::from_json(r#"{"width":4,"height":2,"rows_s":[1,2],"lz4_bytes":[1]}"#)
                .is_err()
        );
        assert!((big.total() - 4.0 * c.total()).abs() < 1e-12);
        assert!(RowCosts::from_json(r#"{"width":4,"height":3,"rows_s":[1,2]}"#).is_err());
    }
}
