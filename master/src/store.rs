//! The master's durable store (`serve --data-dir DIR`): every job, its scene and every
//! accepted piece of its image are on disk, fsynced, before the RPC that brought them is
//! acknowledged, so a master killed at any moment restarts on the same directory with
//! every job and every acknowledged row.
//!
//! Layout: `DIR/jobs/job-<id>.log`, one append-only file per job, and `DIR/job-<id>.png`
//! for finished images (written atomically by the service). A log is a sequence of
//! records, each framed as
//!
//! ```text
//! len: u32 LE (of kind + payload) | crc32: u32 LE (of kind + payload) | kind: u8 | payload
//! ```
//!
//! | kind | payload | when |
//! |---|---|---|
//! | 1 SUBMIT | header JSON length u32, header JSON (name, settings, size, policy, output format, submit instant, name/labels/priority), scene bytes | first record, written to a temp file, fsynced, renamed |
//! | 4 PIECE_RGB8 | y0, y1, x0, x1: u32 LE; then (y1-y0)*(x1-x0)*3 bytes r, g, b | each accepted task of an 8-bit job (every job today), before CompleteTask answers |
//! | 2 PIECE_F32 | y0, y1, x0, x1: u32 LE; then (y1-y0)*(x1-x0)*3 f32 LE | each accepted task of a job with a float output, likewise |
//! | 3 END | state u8 (4 finished, 5 cancelled, 6 failed), error text | on a final state, right after a SUMMARY note (one write, one sync) |
//! | 5 NOTE | JSON [`Note`]: `started`, `priority`, `paused`, `resumed`, `retried` (a later record undoes an END), `summary` ([`Summary`]: timings, shares, counters, instants) | with the first piece (`started`); on each change, before it is acknowledged |
//!
//! `DIR/jobs/next-job-id` holds the id the next job gets (decimal), written before the
//! job's log, so no id is ever given twice, even after `rm` of the newest jobs and a
//! restart (on load the next id is also past every log found).
//!
//! A piece is stored in its job's format ([`PixelFormat`]): 3 bytes a pixel for the PNG,
//! 12 only for a float output. Logs written before 8-bit pieces existed (float pieces, no
//! format in the header) are read: the job is an 8-bit one and its float pieces are
//! quantised as the PNG writer quantises, so its image is the one it would have had. An
//! 8-bit piece in a float job's log is corruption.
//!
//! Why append-only files with a CRC32 per record rather than an embedded database: the
//! data is write-once (a job's pieces never change), the only reads are a full replay at
//! start, deleting a job is deleting one file (its space back at once), and a torn write can
//! only be the last record of one file — which is easy to tell from corruption: an
//! incomplete final record is an unacknowledged write cut by the crash (reported, then
//! dropped), while a complete record whose CRC does not match is corruption (reported; the
//! job comes back FAILED with the offset, its pieces are never used).
//!
//! Owns: the file format, replay and deletion. Must not touch: scheduling (it hands the
//! scheduler [`StoredJob`]s to restore) or the image encoding.

use crate::error::FarmError;
use crate::job::{JobId, JobMeta, JobState, Submission, Summary, TaskPolicy};
use crate::pixels::{PixelFormat, Pixels};
use octofarm_shared::RenderSettings;
use std::collections::HashMap;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

const KIND_SUBMIT: u8 = 1;
const KIND_PIECE_F32: u8 = 2;
const KIND_END: u8 = 3;
const KIND_PIECE_RGB8: u8 = 4;
const KIND_NOTE: u8 = 5;

/// The file with the next job id, in `DIR/jobs`.
const NEXT_ID_FILE: &str = "next-job-id";

/// A change to a job after its submit, stored as a NOTE record (JSON).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "note", rename_all = "snake_case")]
pub enum Note {
    /// Its first task was leased at this instant (microseconds since the Unix epoch).
    Started {
        /// The instant.
        unix_us: u64,
    },
    /// Its priority was set.
    Priority {
        /// The new priority.
        priority: i32,
    },
    /// It was paused.
    Paused,
    /// It was resumed.
    Resumed,
    /// It was retried: the END before this no longer holds.
    Retried,
    /// Its summary when it reached a final state.
    Summary(Box<Summary>),
}

/// Largest record accepted on replay (a 4096-pixel-wide image's whole height is far less):
/// a length over this is corruption, not a reason to allocate.
const MAX_RECORD_BYTES: u32 = 512 << 20;

/// One accepted piece of an image: pixels `[x0, x1)` of rows `[y0, y1)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    /// First row.
    pub y0: u32,
    /// One past the last row.
    pub y1: u32,
    /// First column.
    pub x0: u32,
    /// One past the last column.
    pub x1: u32,
    /// Row-major, in the job's format.
    pub pixels: Pixels,
}

/// A job as replayed from its log.
#[derive(Debug, Clone)]
pub struct StoredJob {
    /// Its id (kept across restarts).
    pub id: JobId,
    /// What was submitted.
    pub sub: Submission,
    /// How it was cut.
    pub policy: TaskPolicy,
    /// Every accepted piece, in the order accepted.
    pub pieces: Vec<Piece>,
    /// Its final state, if it reached one (with the error of a failed job).
    pub end: Option<(JobState, Option<String>)>,
    /// What replay found wrong (a torn tail dropped, or corruption): shown to the operator;
    /// with `corrupt` set, `pieces` stop before the bad record and the job must not resume.
    pub problem: Option<String>,
    /// A complete record failed its CRC or did not decode.
    pub corrupt: bool,
    /// Submit time, microseconds since the Unix epoch (0 in logs written before it was kept).
    pub submitted_unix_us: u64,
    /// First lease, if stored.
    pub started_unix_us: Option<u64>,
    /// The last stored summary.
    pub summary: Option<Summary>,
    /// Paused (and not resumed since).
    pub paused: bool,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Header {
    scene_name: String,
    scene_hash: String,
    settings: RenderSettings,
    width: u32,
    height: u32,
    rows_per_task: Option<u32>,
    policy: String,
    /// Absent in logs from before 8-bit pieces: those jobs are 8-bit.
    #[serde(default)]
    output: PixelFormat,
    #[serde(default)]
    submitted_unix_us: u64,
    #[serde(default)]
    meta: JobMeta,
}

/// The store in a data directory.
#[derive(Debug)]
pub struct Store {
    dir: PathBuf,
    /// Open logs of jobs written to since the start (closed at their END or removal).
    logs: Mutex<HashMap<JobId, Arc<Log>>>,
    /// The id the next job gets, as in `NEXT_ID_FILE`.
    next_id: Mutex<JobId>,
}

/// One job's open log, with group commit: appends are written under `written` in arrival
/// order; whoever then finds no sync running syncs for everyone written so far, and the
/// others wait for a sync that covers their record. Under load one fdatasync acknowledges
/// many pieces (measured in docs/scaling.md); alone, each append is one write + one sync,
/// as before. Nothing is acknowledged before it is on disk.
#[derive(Debug)]
struct Log {
    file: File,
    /// Records written (their count is the sequence number of the last).
    written: Mutex<u64>,
    sync: Mutex<SyncState>,
    synced_cv: Condvar,
}

#[derive(Debug, Default)]
struct SyncState {
    /// Every record up to this sequence number is durable.
    synced: u64,
    /// A thread is in fdatasync now.
    syncing: bool,
    /// fdatasyncs done (for tests and `docs/scaling.md`).
    syncs: u64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Log {
    /// Write `rec` and return once a sync covering it has finished.
    fn append_durable(&self, rec: &[u8], path: &Path) -> Result<(), FarmError> {
        let seq = {
            let mut n = lock(&self.written);
            (&self.file).write_all(rec).map_err(io(path))?;
            *n += 1;
            *n
        };
        let mut st = lock(&self.sync);
        loop {
            if st.synced >= seq {
                return Ok(());
            }
            if st.syncing {
                st = self.synced_cv.wait(st).unwrap_or_else(|p| p.into_inner());
                continue;
            }
            // Lead a sync for everything written so far (ours included).
            st.syncing = true;
            drop(st);
            let target = *lock(&self.written);
            let result = self.file.sync_data();
            st = lock(&self.sync);
            st.syncing = false;
            st.syncs += 1;
            if result.is_ok() {
                st.synced = st.synced.max(target);
            }
            self.synced_cv.notify_all();
            result.map_err(io(path))?;
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> FarmError + '_ {
    move |source| FarmError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Frame one record.
fn record(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut body = Vec::with_capacity(payload.len() + 1);
    body.push(kind);
    body.extend_from_slice(payload);
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

impl Store {
    /// Open (creating) the store under `dir`.
    pub fn open(dir: &Path) -> Result<Store, FarmError> {
        let jobs = dir.join("jobs");
        fs::create_dir_all(&jobs).map_err(io(&jobs))?;
        let counter = jobs.join(NEXT_ID_FILE);
        let next_id = match fs::read_to_string(&counter) {
            Ok(text) => text.trim().parse::<JobId>().map_err(|e| {
                FarmError::Other(format!("{}: {e}: not a job id", counter.display()))
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 1,
            Err(e) => return Err(io(&counter)(e)),
        };
        Ok(Store {
            dir: dir.to_path_buf(),
            logs: Mutex::default(),
            next_id: Mutex::new(next_id.max(1)),
        })
    }

    /// The id the next job gets: past every id this directory ever gave (after
    /// [`Store::load`], past every log found too).
    pub fn next_job_id(&self) -> JobId {
        *lock(&self.next_id)
    }

    /// Write `next` to the counter file (temp file, fsync, rename; the caller syncs the
    /// directory).
    fn write_next_id(&self, next: JobId) -> Result<(), FarmError> {
        let path = self.dir.join("jobs").join(NEXT_ID_FILE);
        let tmp = path.with_extension("tmp");
        {
            let mut f = File::create(&tmp).map_err(io(&tmp))?;
            f.write_all(format!("{next}\n").as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(io(&tmp))?;
        }
        fs::rename(&tmp, &path).map_err(io(&path))
    }

    /// The log of a job.
    pub fn log_path(&self, id: JobId) -> PathBuf {
        self.dir.join("jobs").join(format!("job-{id}.log"))
    }

    /// Where a finished job's PNG goes.
    pub fn image_path(&self, id: JobId) -> PathBuf {
        self.dir.join(format!("job-{id}.png"))
    }

    fn sync_dir(&self) -> Result<(), FarmError> {
        let d = self.dir.join("jobs");
        File::open(&d).and_then(|f| f.sync_all()).map_err(io(&d))
    }

    /// Store a new job: the id counter moved past `id`, then the log written to a temp
    /// file, fsynced, renamed into place, directory fsynced. Returns once it is durable.
    pub fn create(
        &self,
        id: JobId,
        sub: &Submission,
        policy: TaskPolicy,
        submitted_unix_us: u64,
    ) -> Result<(), FarmError> {
        {
            let mut next = lock(&self.next_id);
            if id >= *next {
                self.write_next_id(id + 1)?;
                *next = id + 1;
            }
        }
        let header = Header {
            scene_name: sub.scene_name.clone(),
            scene_hash: sub.scene_hash.clone(),
            settings: sub.settings.clone(),
            width: sub.width,
            height: sub.height,
            rows_per_task: sub.rows_per_task,
            policy: policy.to_string(),
            output: sub.output,
            submitted_unix_us,
            meta: sub.meta.clone(),
        };
        let json = serde_json::to_vec(&header).map_err(|e| FarmError::Other(e.to_string()))?;
        let mut payload = Vec::with_capacity(json.len() + 4 + sub.scene.len());
        payload.extend_from_slice(&(json.len() as u32).to_le_bytes());
        payload.extend_from_slice(&json);
        payload.extend_from_slice(&sub.scene);
        let path = self.log_path(id);
        let tmp = path.with_extension("log.tmp");
        {
            let mut f = File::create(&tmp).map_err(io(&tmp))?;
            f.write_all(&record(KIND_SUBMIT, &payload))
                .and_then(|()| f.sync_all())
                .map_err(io(&tmp))?;
        }
        fs::rename(&tmp, &path).map_err(io(&path))?;
        self.sync_dir()
    }

    /// The job's open log (opened on first use).
    fn log(&self, id: JobId, path: &Path) -> Result<Arc<Log>, FarmError> {
        let mut logs = lock(&self.logs);
        if let Some(l) = logs.get(&id) {
            return Ok(l.clone());
        }
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io(path))?;
        let log = Arc::new(Log {
            file,
            written: Mutex::new(0),
            sync: Mutex::default(),
            synced_cv: Condvar::new(),
        });
        logs.insert(id, log.clone());
        Ok(log)
    }

    fn append(&self, id: JobId, kind: u8, payload: &[u8]) -> Result<(), FarmError> {
        let path = self.log_path(id);
        let log = self.log(id, &path)?;
        log.append_durable(&record(kind, payload), &path)
    }

    /// fdatasyncs done on job `id`'s log since it was opened (0 if it is not open).
    pub fn syncs(&self, id: JobId) -> u64 {
        lock(&self.logs).get(&id).map_or(0, |l| lock(&l.sync).syncs)
    }

    /// Append an accepted piece (in its job's format); returns once it is durable.
    pub fn append_piece(&self, id: JobId, piece: &Piece) -> Result<(), FarmError> {
        let (kind, bytes) = match &piece.pixels {
            Pixels::Rgb8(b) => (KIND_PIECE_RGB8, b.len()),
            Pixels::F32(p) => (KIND_PIECE_F32, p.len() * 12),
        };
        let mut payload = Vec::with_capacity(16 + bytes);
        for v in [piece.y0, piece.y1, piece.x0, piece.x1] {
            payload.extend_from_slice(&v.to_le_bytes());
        }
        match &piece.pixels {
            Pixels::Rgb8(b) => payload.extend_from_slice(b),
            Pixels::F32(p) => {
                for c in p.iter().flatten() {
                    payload.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        self.append(id, kind, &payload)
    }

    /// Append a note; returns once it is durable.
    pub fn append_note(&self, id: JobId, note: &Note) -> Result<(), FarmError> {
        let json = serde_json::to_vec(note).map_err(|e| FarmError::Other(e.to_string()))?;
        self.append(id, KIND_NOTE, &json)
    }

    /// Record a final state, with the job's summary (one write, one sync).
    pub fn append_end(
        &self,
        id: JobId,
        state: JobState,
        error: Option<&str>,
        summary: Option<Summary>,
    ) -> Result<(), FarmError> {
        let code = match state {
            JobState::Finished => 4,
            JobState::Cancelled => 5,
            _ => 6,
        };
        let mut payload = vec![code];
        payload.extend_from_slice(error.unwrap_or("").as_bytes());
        let mut recs = Vec::new();
        if let Some(summary) = summary {
            let json = serde_json::to_vec(&Note::Summary(Box::new(summary)))
                .map_err(|e| FarmError::Other(e.to_string()))?;
            recs.extend(record(KIND_NOTE, &json));
        }
        recs.extend(record(KIND_END, &payload));
        let path = self.log_path(id);
        let result = self
            .log(id, &path)
            .and_then(|log| log.append_durable(&recs, &path));
        // Nothing follows an END: close the file.
        lock(&self.logs).remove(&id);
        result
    }

    /// Delete a job's log and image; its space is reclaimed at once.
    pub fn remove(&self, id: JobId) -> Result<(), FarmError> {
        lock(&self.logs).remove(&id);
        for path in [self.log_path(id), self.image_path(id)] {
            match fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io(&path)(e)),
            }
        }
        self.sync_dir()
    }

    /// Replay every job log, oldest id first. A log that cannot even give its submit is
    /// reported in the second list and left on disk untouched.
    pub fn load(&self) -> Result<(Vec<StoredJob>, Vec<String>), FarmError> {
        let dir = self.dir.join("jobs");
        let mut ids = Vec::new();
        for entry in fs::read_dir(&dir).map_err(io(&dir))? {
            let entry = entry.map_err(io(&dir))?;
            let name = entry.file_name().to_string_lossy().to_string();
            if let Some(id) = name
                .strip_prefix("job-")
                .and_then(|s| s.strip_suffix(".log"))
                .and_then(|s| s.parse::<JobId>().ok())
            {
                ids.push(id);
            } else if name.ends_with(".log.tmp") {
                // A submit that never completed (never acknowledged).
                let _ = fs::remove_file(entry.path());
            }
        }
        ids.sort_unstable();
        if let Some(&last) = ids.last() {
            let mut next = lock(&self.next_id);
            *next = (*next).max(last + 1);
        }
        let (mut jobs, mut unreadable) = (Vec::new(), Vec::new());
        for id in ids {
            let path = self.log_path(id);
            let bytes = fs::read(&path).map_err(io(&path))?;
            match replay(id, &bytes) {
                Ok((job, torn_at)) => {
                    if let Some(at) = torn_at {
                        // Drop the unacknowledged tail so later appends follow a whole record.
                        let f = OpenOptions::new()
                            .write(true)
                            .open(&path)
                            .map_err(io(&path))?;
                        f.set_len(at as u64)
                            .and_then(|()| f.sync_all())
                            .map_err(io(&path))?;
                    }
                    jobs.push(job);
                }
                Err(e) => unreadable.push(format!("{}: {e}", path.display())),
            }
        }
        Ok((jobs, unreadable))
    }
}

/// One step of replay: the next record `(kind, payload)`, the end, or what is wrong with
/// the bytes there (`true` = corruption, `false` = a torn tail).
type Next<'a> = Result<Option<(u8, &'a [u8])>, (String, bool)>;

/// Decode one job's log; `Err` when not even the submit record is whole and sound.
/// The second value is the offset of a torn tail that was dropped.
pub fn replay(id: JobId, bytes: &[u8]) -> Result<(StoredJob, Option<usize>), String> {
    let mut at = 0usize;
    let next = |at: &mut usize| -> Next<'_> {
        if *at == bytes.len() {
            return Ok(None);
        }
        let (Some(len), Some(crc)) = (u32_at(bytes, *at), u32_at(bytes, *at + 4)) else {
            return Err((format!("torn record header at byte {at}"), false));
        };
        if len == 0 || len > MAX_RECORD_BYTES {
            return Err((
                format!("record at byte {at} has impossible length {len}"),
                true,
            ));
        }
        let start = *at + 8;
        let Some(body) = bytes.get(start..start + len as usize) else {
            return Err((
                format!("torn record at byte {at} ({len} bytes announced)"),
                false,
            ));
        };
        if crc32fast::hash(body) != crc {
            return Err((format!("CRC mismatch in the record at byte {at}"), true));
        }
        *at = start + len as usize;
        Ok(Some((body[0], &body[1..])))
    };
    let sub_payload = match next(&mut at) {
        Ok(Some((KIND_SUBMIT, p))) => p,
        Ok(Some((k, _))) => return Err(format!("first record is of kind {k}, not a submit")),
        Ok(None) => return Err("empty log".into()),
        Err((e, _)) => return Err(e),
    };
    let (sub, policy, submitted_unix_us) = decode_submit(sub_payload)?;
    let mut job = StoredJob {
        id,
        sub,
        policy,
        pieces: Vec::new(),
        end: None,
        problem: None,
        corrupt: false,
        submitted_unix_us,
        started_unix_us: None,
        summary: None,
        paused: false,
    };
    let mut torn = None;
    loop {
        let here = at;
        match next(&mut at) {
            Ok(None) => break,
            Ok(Some((kind @ (KIND_PIECE_F32 | KIND_PIECE_RGB8), p))) => {
                match decode_piece(kind, p, &job.sub) {
                    Ok(piece) => job.pieces.push(piece),
                    Err(e) => {
                        job.problem = Some(format!("piece at byte {here}: {e}"));
                        job.corrupt = true;
                        break;
                    }
                }
            }
            Ok(Some((KIND_END, p))) => {
                let state = match p.first() {
                    Some(4) => JobState::Finished,
                    Some(5) => JobState::Cancelled,
                    _ => JobState::Failed,
                };
                let err = String::from_utf8_lossy(p.get(1..).unwrap_or(&[])).to_string();
                job.end = Some((state, (!err.is_empty()).then_some(err)));
                job.paused = false;
            }
            Ok(Some((KIND_NOTE, p))) => match serde_json::from_slice::<Note>(p) {
                Ok(Note::Started { unix_us }) => job.started_unix_us = Some(unix_us),
                Ok(Note::Priority { priority }) => job.sub.meta.priority = priority,
                Ok(Note::Paused) => job.paused = true,
                Ok(Note::Resumed) => job.paused = false,
                Ok(Note::Retried) => job.end = None,
                Ok(Note::Summary(s)) => job.summary = Some(*s),
                Err(e) => {
                    job.problem = Some(format!("note at byte {here}: {e}"));
                    job.corrupt = true;
                    break;
                }
            },
            Ok(Some((k, _))) => {
                job.problem = Some(format!("unknown record kind {k} at byte {here}"));
                job.corrupt = true;
                break;
            }
            Err((e, corrupt)) => {
                if corrupt {
                    job.corrupt = true;
                } else {
                    torn = Some(here);
                }
                job.problem = Some(e);
                break;
            }
        }
    }
    Ok((job, torn))
}

fn decode_submit(p: &[u8]) -> Result<(Submission, TaskPolicy, u64), String> {
    let n = u32_at(p, 0).ok_or("short submit record")? as usize;
    let json = p.get(4..4 + n).ok_or("short submit header")?;
    let h: Header = serde_json::from_slice(json).map_err(|e| format!("submit header: {e}"))?;
    let scene = p[4 + n..].to_vec();
    if octofarm_proto::scene_hash(&scene) != h.scene_hash {
        return Err("the scene does not match its hash".into());
    }
    let policy = TaskPolicy::parse(&h.policy)?;
    crate::limits::check_image_size(h.width, h.height).map_err(|e| e.to_string())?;
    if h.width == 0 || h.height == 0 {
        return Err("empty image size".into());
    }
    Ok((
        Submission {
            scene_name: h.scene_name,
            scene: Arc::new(scene),
            scene_hash: h.scene_hash,
            settings: h.settings,
            width: h.width,
            height: h.height,
            rows_per_task: h.rows_per_task,
            output: h.output,
            meta: h.meta,
        },
        policy,
        h.submitted_unix_us,
    ))
}

fn decode_piece(kind: u8, p: &[u8], sub: &Submission) -> Result<Piece, String> {
    let v: Vec<u32> = (0..4).filter_map(|i| u32_at(p, i * 4)).collect();
    let [y0, y1, x0, x1] = v[..] else {
        return Err("short piece".into());
    };
    if !(y0 < y1 && y1 <= sub.height && x0 < x1 && x1 <= sub.width) {
        return Err(format!(
            "piece {y0}..{y1} x {x0}..{x1} is outside the image"
        ));
    }
    let n = (y1 - y0) as usize * (x1 - x0) as usize;
    let data = &p[16..];
    let per_pixel = if kind == KIND_PIECE_RGB8 { 3 } else { 12 };
    if data.len() != n * per_pixel {
        return Err(format!("{} pixel bytes for {n} pixels", data.len()));
    }
    let pixels = if kind == KIND_PIECE_RGB8 {
        if sub.output == PixelFormat::F32 {
            return Err("an 8-bit piece in the log of a job with a float output".into());
        }
        Pixels::Rgb8(data.to_vec())
    } else {
        let px: Vec<[f32; 3]> = data
            .chunks_exact(12)
            .map(|c| {
                let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                [f(0), f(4), f(8)]
            })
            .collect();
        // What the master accepted was finite and non-negative; anything else is damage.
        crate::limits::check_pixels(&px).map_err(|e| e.to_string())?;
        Pixels::F32(px)
    };
    Ok(Piece {
        y0,
        y1,
        x0,
        x1,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sub() -> Submission {
        let scene =
            b"v\nfrom 0 0 1\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 4 2\n".to_vec();
        Submission {
            scene_name: "t.nff".into(),
            scene_hash: octofarm_proto::scene_hash(&scene),
            scene: Arc::new(scene),
            settings: RenderSettings::default(),
            width: 4,
            height: 2,
            rows_per_task: None,
            output: PixelFormat::Rgb8,
            meta: JobMeta::default(),
        }
    }

    fn piece(y: u32, v: u8) -> Piece {
        Piece {
            y0: y,
            y1: y + 1,
            x0: 0,
            x1: 4,
            pixels: Pixels::Rgb8([v, v.wrapping_add(64), v.wrapping_add(128)].repeat(4)),
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("octofarm-store-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_job_round_trips_with_its_pieces_and_end() {
        let dir = tmp("roundtrip");
        let s = Store::open(&dir).unwrap();
        s.create(7, &sub(), TaskPolicy::Rows(1), 0).unwrap();
        s.append_piece(7, &piece(1, 128)).unwrap();
        s.append_piece(7, &piece(0, 32)).unwrap();
        s.append_end(7, JobState::Finished, None, None).unwrap();
        let (jobs, bad) = s.load().unwrap();
        assert!(bad.is_empty());
        assert_eq!(jobs.len(), 1);
        let j = &jobs[0];
        assert_eq!((j.id, j.sub.width, j.sub.height), (7, 4, 2));
        assert_eq!(j.pieces, vec![piece(1, 128), piece(0, 32)]);
        assert_eq!(j.end, Some((JobState::Finished, None)));
        assert!(j.problem.is_none() && !j.corrupt);
        s.remove(7).unwrap();
        assert!(s.load().unwrap().0.is_empty());
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_torn_tail_is_reported_dropped_and_appending_goes_on() {
        let dir = tmp("torn");
        let s = Store::open(&dir).unwrap();
        s.create(1, &sub(), TaskPolicy::Rows(1), 0).unwrap();
        s.append_piece(1, &piece(0, 128)).unwrap();
        let path = s.log_path(1);
        let whole = fs::read(&path).unwrap().len();
        s.append_piece(1, &piece(1, 192)).unwrap();
        // Cut the last record in half, as a crash during the write would.
        let f = OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(whole as u64 + 20).unwrap();
        let (jobs, _) = s.load().unwrap();
        assert_eq!(jobs[0].pieces, vec![piece(0, 128)]);
        assert!(!jobs[0].corrupt);
        assert!(jobs[0].problem.as_deref().unwrap().contains("torn"));
        assert_eq!(fs::read(&path).unwrap().len(), whole, "tail truncated");
        s.append_piece(1, &piece(1, 192)).unwrap();
        let (jobs, _) = s.load().unwrap();
        assert_eq!(jobs[0].pieces.len(), 2);
        assert!(jobs[0].problem.is_none());
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_flipped_bit_is_corruption_not_data() {
        let dir = tmp("flip");
        let s = Store::open(&dir).unwrap();
        s.create(3, &sub(), TaskPolicy::Rows(1), 0).unwrap();
        let path = s.log_path(3);
        let before = fs::read(&path).unwrap().len();
        s.append_piece(3, &piece(0, 128)).unwrap();
        let mut bytes = fs::read(&path).unwrap();
        bytes[before + 30] ^= 0x10;
        fs::write(&path, &bytes).unwrap();
        let (jobs, _) = s.load().unwrap();
        assert!(jobs[0].corrupt);
        assert!(jobs[0].pieces.is_empty(), "the bad piece is never used");
        assert!(jobs[0].problem.as_deref().unwrap().contains("CRC"));
        // A damaged submit record makes the whole log unreadable, reported by name.
        bytes[10] ^= 0x01;
        fs::write(&path, &bytes).unwrap();
        let (jobs, bad) = s.load().unwrap();
        assert!(jobs.is_empty());
        assert!(bad[0].contains("job-3.log"), "{bad:?}");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn pieces_are_stored_in_their_jobs_format_and_old_float_logs_are_read() {
        // Proves: an 8-bit job's piece takes 3 bytes a pixel on disk (plus framing), a
        // float piece 12; a log from before 8-bit pieces (no output format in the header,
        // float pieces) replays as an 8-bit job with its float pieces; an 8-bit piece in a
        // float job's log is corruption.
        let dir = tmp("formats");
        let s = Store::open(&dir).unwrap();
        s.create(1, &sub(), TaskPolicy::Rows(1), 0).unwrap();
        let path = s.log_path(1);
        let before = fs::read(&path).unwrap().len();
        s.append_piece(1, &piece(0, 9)).unwrap();
        let rgb8_record = fs::read(&path).unwrap().len() - before;
        assert_eq!(rgb8_record, 8 + 1 + 16 + 4 * 3);
        let float = Piece {
            pixels: Pixels::F32(vec![[0.5, 0.25, 2.0]; 4]),
            ..piece(1, 0)
        };
        s.append_piece(1, &float).unwrap();
        let float_record = fs::read(&path).unwrap().len() - before - rgb8_record;
        assert_eq!(float_record, 8 + 1 + 16 + 4 * 12);
        // The old format: the header without `output`, then float pieces.
        let mut header = serde_json::to_value(Header {
            scene_name: "t.nff".into(),
            scene_hash: sub().scene_hash,
            settings: RenderSettings::default(),
            width: 4,
            height: 2,
            rows_per_task: None,
            policy: "rows:1".into(),
            output: PixelFormat::F32,
            submitted_unix_us: 0,
            meta: JobMeta::default(),
        })
        .unwrap();
        header.as_object_mut().unwrap().remove("output");
        let json = serde_json::to_vec(&header).unwrap();
        let mut payload = (json.len() as u32).to_le_bytes().to_vec();
        payload.extend_from_slice(&json);
        payload.extend_from_slice(&sub().scene);
        let mut old = record(KIND_SUBMIT, &payload);
        let float_piece = &fs::read(&path).unwrap()[before + rgb8_record..];
        old.extend_from_slice(float_piece);
        let (job, torn) = replay(2, &old).unwrap();
        assert_eq!(
            (job.sub.output, torn, job.corrupt),
            (PixelFormat::Rgb8, None, false)
        );
        assert_eq!(job.pieces, vec![float.clone()]);
        // A float job's log with an 8-bit piece.
        let floats = Submission {
            output: PixelFormat::F32,
            ..sub()
        };
        s.create(3, &floats, TaskPolicy::Rows(1), 0).unwrap();
        s.append_piece(3, &float).unwrap();
        s.append_piece(3, &piece(0, 9)).unwrap();
        let (jobs, _) = s.load().unwrap();
        let j = jobs.iter().find(|j| j.id == 3).unwrap();
        assert!(j.corrupt, "{:?}", j.problem);
        assert_eq!(j.pieces, vec![float]);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn replay_of_random_garbage_never_panics() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut good = Vec::new();
        good.extend(record(KIND_SUBMIT, b"\x02\0\0\0{}"));
        for n in 0..2000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mut b = good.clone();
            b.extend((0..(x % 64)).map(|i| (x >> (i % 56)) as u8));
            if n % 2 == 0 && !b.is_empty() {
                let i = (x as usize) % b.len();
                b[i] ^= (x >> 8) as u8;
            }
            let _ = replay(1, &b);
        }
    }
    #[test]
    fn concurrent_appends_share_syncs_and_all_replay() {
        // Proves: group commit: 8 threads x 50 pieces each return only once durable, every
        // piece replays intact, no more fdatasyncs than pieces were needed; a lone writer
        // still syncs once per piece.
        let dir = tmp("group-commit");
        let store = Arc::new(Store::open(&dir).unwrap());
        let tall = Submission {
            height: 400,
            ..sub()
        };
        store.create(1, &tall, TaskPolicy::Rows(1), 0).unwrap();
        std::thread::scope(|sc| {
            for t in 0..8u32 {
                let store = store.clone();
                sc.spawn(move || {
                    for i in 0..50u32 {
                        let y = t * 50 + i;
                        store.append_piece(1, &piece(y, y as u8)).unwrap();
                    }
                });
            }
        });
        let syncs = store.syncs(1);
        assert!((1..=400).contains(&syncs), "{syncs}");
        eprintln!("group commit: 400 pieces from 8 threads took {syncs} fdatasyncs");
        store.create(2, &sub(), TaskPolicy::Rows(1), 0).unwrap();
        store.append_piece(2, &piece(0, 128)).unwrap();
        store.append_piece(2, &piece(1, 128)).unwrap();
        assert_eq!(store.syncs(2), 2, "alone: one sync per piece");
        let (jobs, problems) = store.load().unwrap();
        assert!(problems.is_empty(), "{problems:?}");
        let job = jobs.iter().find(|j| j.id == 1).unwrap();
        let mut rows: Vec<u32> = job.pieces.iter().map(|p| p.y0).collect();
        rows.sort_unstable();
        assert_eq!(rows, (0..400).collect::<Vec<_>>());
        assert!(job.pieces.iter().all(|p| *p == piece(p.y0, p.y0 as u8)));
        let _ = fs::remove_dir_all(&dir);
    }
}
