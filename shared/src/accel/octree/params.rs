//! Octree parameters (`--max-objects`, `--max-tree-depth`, `--maps`) and
//! their defaults. Owns names, defaults and limits; must not build.

use serde::{Deserialize, Serialize};

/// Which of the thesis' pointer maps the threaded search uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Maps {
    /// Map 1 only (Table I): siblings, else the parent's neighbour; edge and
    /// corner exits search from the root.
    #[serde(rename = "1")]
    M1,
    /// Maps 1 and 2: pointers refined to same-size neighbours at build time.
    #[serde(rename = "12")]
    M12,
    /// Maps 1, 2 and 3: edge and corner exits hop pointer to pointer.
    #[default]
    #[serde(rename = "123")]
    M123,
}

impl Maps {
    /// Every accepted name.
    pub const NAMES: &'static [&'static str] = &["1", "12", "123"];

    /// True when Map 2 (same-size refinement) is on.
    pub fn two(self) -> bool {
        matches!(self, Maps::M12 | Maps::M123)
    }

    /// True when Map 3 (edge and corner hops) is on.
    pub fn three(self) -> bool {
        matches!(self, Maps::M123)
    }
}

impl std::fmt::Display for Maps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Maps::M1 => "1",
            Maps::M12 => "12",
            Maps::M123 => "123",
        })
    }
}

impl std::str::FromStr for Maps {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "1" => Ok(Maps::M1),
            "12" => Ok(Maps::M12),
            "123" => Ok(Maps::M123),
            _ => Err(format!(
                "unknown maps `{s}`: expected one of {}",
                Maps::NAMES.join(", ")
            )),
        }
    }
}

/// The thesis' limit of objects per voxel before it splits.
pub const DEFAULT_MAX_OBJECTS: usize = 8;
/// Default deepest octree level (the root is level 0). Chosen from the depth
/// sweep in `docs/octree-benchmark.md`: going from 8 to 10 cuts object tests
/// 2x on `balls-4` and 6x on `tree-11` (whose tree is a small part of a cube
/// sized by its floor); 12 gains little more on any scene.
pub const DEFAULT_MAX_DEPTH: u32 = 10;
/// Deepest level accepted: 2^-20 of the cube is far below any feature we
/// render, and node counts explode long before.
pub const MAX_DEPTH_LIMIT: u32 = 20;

/// How the octree is built and walked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct OctreeParams {
    /// A voxel listing more objects than this splits into 8 (the thesis used 8).
    pub max_objects: usize,
    /// Deepest level a voxel may split to (root = 0).
    pub max_depth: u32,
    /// Pointer maps of the threaded search.
    pub maps: Maps,
}

impl Default for OctreeParams {
    fn default() -> Self {
        OctreeParams {
            max_objects: DEFAULT_MAX_OBJECTS,
            max_depth: DEFAULT_MAX_DEPTH,
            maps: Maps::M123,
        }
    }
}

impl OctreeParams {
    /// Check against the limits; the message names the offending value.
    pub fn validate(&self) -> Result<(), String> {
        if self.max_objects == 0 {
            return Err("max objects per voxel must be at least 1".into());
        }
        if self.max_depth > MAX_DEPTH_LIMIT {
            return Err(format!(
                "max tree depth {} is outside 0..={MAX_DEPTH_LIMIT}",
                self.max_depth
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_round_trip_through_text_and_serde() {
        for m in [Maps::M1, Maps::M12, Maps::M123] {
            assert_eq!(m.to_string().parse::<Maps>().unwrap(), m);
            let js = serde_json::to_string(&m).unwrap();
            assert_eq!(serde_json::from_str::<Maps>(&js).unwrap(), m);
        }
        assert!("13".parse::<Maps>().is_err());
    }
}
