//! `octofarm-e2e`: no code of its own. The workspace root is a package only so that the
//! end-to-end tests in `tests/` (one file per behaviour, helpers in `tests/common/`) can
//! depend on every crate of the farm. Must not grow library code: that belongs in a crate.
