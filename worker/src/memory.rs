//! A worker's memory budget (`--max-memory`): parsing sizes such as `512M`,
//! `2G` or `1GiB`, the default (half of the machine's memory, or of the
//! cgroup's limit when one is set), and the refusal message naming both
//! figures. Owns the budget's value and wording; must not build or render
//! (the bound itself is `octofarm_shared::accel::memory`).

/// Parse a byte count: a number (decimals allowed) with an optional unit,
/// `B`, `K`, `M`, `G` or `T`, each also spelled `KB`/`KiB` and so on; every
/// unit is a power of 1024 and case does not matter. `0` is refused (a worker
/// with no budget can render nothing).
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{text:?} is not a size (e.g. 512M, 2G, 1GiB)"))?;
    let unit = unit.trim().to_ascii_lowercase();
    let scale: u64 = match unit.as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        _ => {
            return Err(format!(
                "{text:?}: unknown unit {unit:?} (use B, K, M, G or T, optionally KiB, MiB...)"
            ));
        }
    };
    let bytes = value * scale as f64;
    if !bytes.is_finite() || bytes >= u64::MAX as f64 {
        return Err(format!("{text:?} is too large"));
    }
    let bytes = bytes as u64;
    if bytes == 0 {
        return Err(format!(
            "{text:?}: the memory budget must be at least 1 byte"
        ));
    }
    Ok(bytes)
}

/// Half of the memory this process may use: the cgroup v2 limit
/// (`/sys/fs/cgroup/memory.max`) when one is set, else `/proc/meminfo`'s
/// MemTotal; 4 GiB when neither can be read.
pub fn default_max_memory() -> u64 {
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| mem_total(&s));
    let limit = match (cgroup, total) {
        (Some(c), Some(t)) => c.min(t),
        (Some(c), None) => c,
        (None, Some(t)) => t,
        (None, None) => 8 << 30,
    };
    (limit / 2).max(1)
}

/// MemTotal in bytes from the text of `/proc/meminfo`.
fn mem_total(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// A byte count for people: `3.2 GB`, `512.0 MB`, `900 B` (powers of 1024).
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["KB", "MB", "GB", "TB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut v = bytes as f64 / 1024.0;
    let mut unit = 0;
    while v >= 1024.0 && unit < UNITS.len() - 1 {
        v /= 1024.0;
        unit += 1;
    }
    format!("{v:.1} {}", UNITS[unit])
}

/// Why a scene was refused: its bound against the budget, naming the flag.
pub fn refusal(objects: usize, needed: u64, budget: u64) -> String {
    format!(
        "the scene's accelerators ({objects} objects) need up to {}, over this worker's \
         --max-memory {}",
        format_bytes(needed),
        format_bytes(budget)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_bytes("1000").unwrap(), 1000);
        assert_eq!(parse_bytes("512M").unwrap(), 512 << 20);
        assert_eq!(parse_bytes("2G").unwrap(), 2 << 30);
        assert_eq!(parse_bytes("1GiB").unwrap(), 1 << 30);
        assert_eq!(parse_bytes("1.5k").unwrap(), 1536);
        assert_eq!(parse_bytes(" 4 MB ").unwrap(), 4 << 20);
    }

    #[test]
    fn bad_sizes_are_refused_with_the_text() {
        for bad in ["", "G", "12X", "0", "0M", "1e30T", "-1G"] {
            let e = parse_bytes(bad).unwrap_err();
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
    }

    #[test]
    fn mem_total_reads_kib() {
        let text = "MemTotal:       16384 kB\nMemFree:   1 kB\n";
        assert_eq!(mem_total(text), Some(16384 * 1024));
        assert_eq!(mem_total("MemFree: 1 kB\n"), None);
    }

    #[test]
    fn default_is_positive_and_below_the_machine() {
        let d = default_max_memory();
        assert!(d > 0);
        if let Some(t) = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| mem_total(&s))
        {
            assert!(d <= t / 2, "{d} > half of {t}");
        }
    }

    #[test]
    fn refusal_names_both_figures() {
        let m = refusal(7, 3_435_973_837, 1 << 30);
        assert!(m.contains("need up to 3.2 GB"), "{m}");
        assert!(m.contains("--max-memory 1.0 GB"), "{m}");
    }
}
