//! What the master accepts from a peer, in one place: sizes of names, messages, images and
//! lists, and the checks on a task's pixels. Every RPC handler calls these before it
//! touches the scheduler, so nothing a peer sends can make the master allocate without
//! bound, panic, or put a bad value into an image.
//!
//! Owns: the limits and their checks (each a [`FarmError`] that maps to INVALID_ARGUMENT or
//! RESOURCE_EXHAUSTED). Must not touch: render settings' own ranges
//! (`RenderSettings::validate` in `octofarm-shared`) or scheduling.

use crate::error::FarmError;

/// Longest scene or worker name, in bytes (listings and parser messages show it).
pub const MAX_NAME_BYTES: usize = 1024;

/// Longest job name (`submit --name`), in bytes.
pub const MAX_JOB_NAME_BYTES: usize = 128;

/// Most labels on one job (`submit --label`, repeated).
pub const MAX_LABELS: usize = 16;

/// Longest label key, in bytes (1 at least; letters, digits and `._/-`).
pub const MAX_LABEL_KEY_BYTES: usize = 64;

/// Longest label value, in bytes.
pub const MAX_LABEL_VALUE_BYTES: usize = 128;

/// Jobs in a ListJobs page when the request does not say.
pub const DEFAULT_PAGE_SIZE: usize = 100;

/// Most jobs in one ListJobs page (a larger page_size is taken as this).
pub const MAX_PAGE_SIZE: usize = 1000;

/// Longest failure message kept from a ReleaseTask (longer ones are cut, not refused).
pub const MAX_MESSAGE_CHARS: usize = 2048;

/// Most pixels in one job's image (4096 x 4096): the master keeps every job's pixels in
/// memory (3 bytes each for the 8-bit PNG, 48 MiB at this size; 12 for a float output),
/// so this bounds what one submit can cost.
pub const MAX_JOB_PIXELS: u64 = 4096 * 4096;

/// Most render threads a worker may announce.
pub const MAX_WORKER_THREADS: u32 = 4096;

/// Most lease ids in one heartbeat (a worker holds a few).
pub const MAX_HEARTBEAT_LEASES: usize = 4096;

/// Most leases handed in as one run (a worker asks for a few rows at a time).
pub const MAX_RUN_LEASES: usize = 4096;

/// Most worker registrations the master keeps: past this, registering forgets the longest
/// silent one without a live lease (so a client registering in a loop costs a bounded
/// amount; a forgotten worker is told to register again).
pub const MAX_REGISTRATIONS: usize = 4096;

/// Refuse a hand-in of no lease or of more than [`MAX_RUN_LEASES`] leases.
pub fn check_run(leases: usize) -> Result<(), FarmError> {
    if leases == 0 {
        return Err(FarmError::BadRun("no lease handed in".into()));
    }
    if leases > MAX_RUN_LEASES {
        return Err(FarmError::BadRun(format!(
            "{leases} leases, over the {MAX_RUN_LEASES} limit"
        )));
    }
    Ok(())
}

/// Refuse a name over [`MAX_NAME_BYTES`] or with control characters.
pub fn check_name(what: &str, name: &str) -> Result<(), FarmError> {
    if name.len() > MAX_NAME_BYTES {
        return Err(FarmError::InvalidSettings(format!(
            "{what} of {} bytes is over the {MAX_NAME_BYTES}-byte limit",
            name.len()
        )));
    }
    if name.chars().any(char::is_control) {
        return Err(FarmError::InvalidSettings(format!(
            "{what} contains control characters"
        )));
    }
    Ok(())
}

/// Refuse a job name over [`MAX_JOB_NAME_BYTES`] or with control characters.
pub fn check_job_name(name: &str) -> Result<(), FarmError> {
    if name.len() > MAX_JOB_NAME_BYTES {
        return Err(FarmError::InvalidSettings(format!(
            "job name of {} bytes is over the {MAX_JOB_NAME_BYTES}-byte limit",
            name.len()
        )));
    }
    check_name("job name", name)
}

/// Refuse more than [`MAX_LABELS`] labels, a key that is empty, over
/// [`MAX_LABEL_KEY_BYTES`] or not of letters, digits and `._/-`, or a value over
/// [`MAX_LABEL_VALUE_BYTES`] or with control characters.
pub fn check_labels<'a>(
    labels: impl IntoIterator<Item = (&'a String, &'a String)>,
) -> Result<(), FarmError> {
    let bad = |m: String| Err(FarmError::InvalidSettings(m));
    for (n, (k, v)) in labels.into_iter().enumerate() {
        if n >= MAX_LABELS {
            return bad(format!("more than {MAX_LABELS} labels"));
        }
        if k.is_empty()
            || k.len() > MAX_LABEL_KEY_BYTES
            || !k
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._/-".contains(c))
        {
            return bad(format!(
                "label key {:?}: 1 to {MAX_LABEL_KEY_BYTES} bytes of letters, digits and ._/-",
                clip(k)
            ));
        }
        if v.len() > MAX_LABEL_VALUE_BYTES {
            return bad(format!(
                "label {k}: value of {} bytes is over the {MAX_LABEL_VALUE_BYTES}-byte limit",
                v.len()
            ));
        }
        check_name("label value", v)?;
    }
    Ok(())
}

/// Refuse an image over [`MAX_JOB_PIXELS`].
pub fn check_image_size(width: u32, height: u32) -> Result<(), FarmError> {
    let px = u64::from(width) * u64::from(height);
    if px > MAX_JOB_PIXELS {
        return Err(FarmError::InvalidSettings(format!(
            "image {width}x{height} has {px} pixels, over the {MAX_JOB_PIXELS}-pixel limit"
        )));
    }
    Ok(())
}

/// Refuse a result with a NaN, an infinity or a negative channel: the renderer makes only
/// finite, non-negative linear RGB, so anything else is a broken or hostile worker.
pub fn check_pixels(pixels: &[[f32; 3]]) -> Result<(), FarmError> {
    match pixels
        .iter()
        .flatten()
        .position(|c| !(c.is_finite() && *c >= 0.0))
    {
        None => Ok(()),
        Some(i) => Err(FarmError::BadPixels {
            index: i / 3,
            value: pixels[i / 3][i % 3],
        }),
    }
}

/// Refuse a heartbeat with more than [`MAX_HEARTBEAT_LEASES`] ids.
pub fn check_heartbeat(leases: usize) -> Result<(), FarmError> {
    if leases > MAX_HEARTBEAT_LEASES {
        return Err(FarmError::InvalidSettings(format!(
            "heartbeat with {leases} leases, over the {MAX_HEARTBEAT_LEASES} limit"
        )));
    }
    Ok(())
}

/// A peer's free text cut to [`MAX_MESSAGE_CHARS`] characters.
pub fn clip(message: &str) -> &str {
    match message.char_indices().nth(MAX_MESSAGE_CHARS) {
        Some((i, _)) => &message[..i],
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_bounded_and_printable() {
        assert!(check_name("scene name", "balls.nff").is_ok());
        assert!(check_name("scene name", &"x".repeat(MAX_NAME_BYTES + 1)).is_err());
        assert!(check_name("worker name", "a\u{1b}[2J").is_err());
    }

    #[test]
    fn job_names_and_labels_are_bounded() {
        use std::collections::BTreeMap;
        assert!(check_job_name(&"n".repeat(MAX_JOB_NAME_BYTES)).is_ok());
        assert!(check_job_name(&"n".repeat(MAX_JOB_NAME_BYTES + 1)).is_err());
        let labels = |n: usize| -> BTreeMap<String, String> {
            (0..n).map(|i| (format!("k{i}"), "v".into())).collect()
        };
        assert!(check_labels(&labels(MAX_LABELS)).is_ok());
        assert!(check_labels(&labels(MAX_LABELS + 1)).is_err());
        for key in ["", "a b", "a=b", &"k".repeat(MAX_LABEL_KEY_BYTES + 1)] {
            let one: BTreeMap<String, String> = [(key.to_string(), "v".to_string())].into();
            assert!(check_labels(&one).is_err(), "{key:?}");
        }
        let long: BTreeMap<String, String> =
            [("k".into(), "v".repeat(MAX_LABEL_VALUE_BYTES + 1))].into();
        assert!(check_labels(&long).is_err());
        let ok: BTreeMap<String, String> = [("team/shot-1.a_b".into(), "x y".into())].into();
        assert!(check_labels(&ok).is_ok());
    }

    #[test]
    fn images_over_the_pixel_limit_are_refused() {
        assert!(check_image_size(4096, 4096).is_ok());
        assert!(check_image_size(4097, 4096).is_err());
        assert!(check_image_size(u32::MAX, u32::MAX).is_err());
    }

    #[test]
    fn only_finite_non_negative_pixels_pass() {
        assert!(check_pixels(&[[0.0, 0.5, 1e6]]).is_ok());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.5] {
            let e = check_pixels(&[[0.0; 3], [0.0, bad, 0.0]]).unwrap_err();
            assert!(matches!(e, FarmError::BadPixels { index: 1, .. }), "{e}");
        }
    }

    #[test]
    fn clip_cuts_on_a_character_boundary() {
        let long = "é".repeat(MAX_MESSAGE_CHARS + 5);
        assert_eq!(clip(&long).chars().count(), MAX_MESSAGE_CHARS);
        assert_eq!(clip("short"), "short");
    }
}
