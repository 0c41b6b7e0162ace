//! A bounded fuzz harness, runnable in CI: random and mutated inputs for the NFF parser and
//! for every request message the master decodes (prost decoding, the wire -> domain
//! conversions, the store's log replay), each run under `catch_unwind`. The count is
//! `OCTOFARM_FUZZ_N` (default 3000 per target, so CI stays quick); the summary line gives
//! inputs tried and panics found. Mutations: bit flips, byte insert/delete, splices of
//! shipped scenes, numbers replaced by extremes (NaN, 1e308, -0, huge counts).

use octofarm_proto::v1;
use prost::Message;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// xorshift64*: seeded, so a failure is reproducible from its index.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn count() -> usize {
    std::env::var("OCTOFARM_FUZZ_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000)
}

const EXTREMES: &[&str] = &[
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "0",
    "-0",
    "4294967295",
    "99999999999",
    "1e-320",
    "-1",
    "",
];

fn mutate(rng: &mut Rng, base: &[u8], corpus: &[Vec<u8>]) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(b.len() + 1);
                b.insert(i, rng.next() as u8);
            }
            2 if !b.is_empty() => {
                let i = rng.below(b.len());
                let n = rng.below(16).min(b.len() - i);
                b.drain(i..i + n);
            }
            3 => {
                // Replace a number-looking token with an extreme.
                let s = String::from_utf8_lossy(&b).to_string();
                let toks: Vec<&str> = s.split_whitespace().collect();
                if !toks.is_empty() {
                    let t = toks[rng.below(toks.len())];
                    let e = EXTREMES[rng.below(EXTREMES.len())];
                    b = s.replacen(t, e, 1).into_bytes();
                }
            }
            4 => {
                // Splice a slice of another scene in.
                let o = &corpus[rng.below(corpus.len())];
                let i = rng.below(o.len());
                let n = rng.below(200).min(o.len() - i);
                let at = rng.below(b.len() + 1);
                b.splice(at..at, o[i..i + n].iter().copied());
            }
            _ => {
                let n = rng.below(64);
                b.extend((0..n).map(|_| rng.next() as u8));
            }
        }
    }
    b
}

fn corpus() -> Vec<Vec<u8>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut out = Vec::new();
    for sub in ["spd", "thesis"] {
        let Ok(rd) = std::fs::read_dir(root.join(sub)) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "nff")
                && let Ok(b) = std::fs::read(&p)
                && b.len() < 64 << 10
            {
                out.push(b);
            }
        }
    }
    out.push(b"v\nfrom 0 0 1\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 8 8\nb 0 0 0\nl 1 1 1\nf 1 0 0 0.5 0.5 10 0 1\ns 0 0 0 0.5\np 3\n0 0 0\n1 0 0\n0 1 0\n".to_vec());
    out
}

#[test]
fn the_nff_parser_never_panics_on_random_or_mutated_scenes() {
    // Proves: N inputs (random bytes, mutated shipped scenes) give Ok or an Err, never a panic.
    let corpus = corpus();
    let mut rng = Rng(0x005e_ed0f_0c7a);
    let (n, mut panics) = (count(), Vec::new());
    for i in 0..n {
        let input = if i % 10 == 0 {
            (0..rng.below(256)).map(|_| rng.next() as u8).collect()
        } else {
            let base = &corpus[rng.below(corpus.len())];
            // Mostly short prefixes keep each parse cheap; sometimes the whole scene.
            let cut = if rng.below(8) == 0 {
                base.len()
            } else {
                rng.below(base.len().min(2048))
            };
            mutate(&mut rng, &base[..cut], &corpus)
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            let _ = octofarm_shared::nff::parse_bytes(&input, "fuzz.nff");
        }));
        if r.is_err() {
            panics.push(i);
        }
    }
    println!("fuzz nff: {n} inputs tried, {} panics", panics.len());
    assert!(
        panics.is_empty(),
        "panicking inputs (index, seed fixed): {panics:?}"
    );
}

/// Decode `bytes` as every request type and run the conversions the master applies.
fn decode_all(bytes: &[u8]) {
    if let Ok(m) = v1::SubmitJobRequest::decode(bytes)
        && let Some(s) = &m.settings
        && let Ok(settings) = octofarm_shared::RenderSettings::try_from(s)
    {
        let _ = settings.validate();
    }
    if let Ok(m) = v1::CompleteTaskRequest::decode(bytes) {
        if let Ok(px) = octofarm_proto::convert::pixels_from_wire(&m.pixels) {
            let _ = octofarm_master::limits::check_pixels(&px);
        }
        let _ = octofarm_proto::convert::counters_from_wire(&m.counters);
    }
    let _ = v1::RegisterRequest::decode(bytes)
        .map(|m| octofarm_master::limits::check_name("worker name", &m.name));
    let _ = v1::LeaseTaskRequest::decode(bytes);
    let _ = v1::HeartbeatRequest::decode(bytes);
    let _ = v1::ReleaseTaskRequest::decode(bytes)
        .map(|m| octofarm_master::limits::clip(&m.message).len());
    let _ = v1::FetchSceneRequest::decode(bytes);
    let _ = v1::GetJobRequest::decode(bytes);
    let _ = v1::WatchJobRequest::decode(bytes);
    let _ = v1::CancelJobRequest::decode(bytes);
    let _ = v1::FetchImageRequest::decode(bytes);
    let _ = v1::DeleteJobRequest::decode(bytes);
    let _ = octofarm_master::store::replay(1, bytes);
}

#[test]
fn request_decoding_never_panics_on_random_or_mutated_messages() {
    // Proves: N inputs decoded as every request type (plus settings conversion, pixel
    // checks and store replay) never panic; seeds are valid encodings of each request.
    let seeds: Vec<Vec<u8>> = vec![
        v1::SubmitJobRequest {
            scene: corpus().remove(0),
            scene_name: "a.nff".into(),
            settings: Some(v1::RenderSettings {
                width: 16,
                height: 9,
                max_depth: Some(5),
                cutoff: Some(0.01),
                spp: Some(4),
                accel: "auto".into(),
                aa: "adaptive".into(),
                ..Default::default()
            }),
            rows_per_task: 2,
            ..Default::default()
        }
        .encode_to_vec(),
        v1::CompleteTaskRequest {
            worker_id: 3,
            lease_ids: vec![9],
            pixels: vec![0.5; 48],
            counters: vec![v1::Counter {
                name: "rays".into(),
                value: 7,
            }],
            render_us: 4000,
            lease_next: true,
            ..Default::default()
        }
        .encode_to_vec(),
        v1::HeartbeatRequest {
            worker_id: 1,
            lease_ids: vec![1, 2, 3],
        }
        .encode_to_vec(),
        v1::RegisterRequest {
            name: "w".into(),
            threads: 2,
            version: "0.1".into(),
            pid: 0,
        }
        .encode_to_vec(),
    ];
    let mut rng = Rng(0x00de_c0de);
    let (n, mut panics) = (count(), Vec::new());
    for i in 0..n {
        let input = if i % 10 == 0 {
            (0..rng.below(128)).map(|_| rng.next() as u8).collect()
        } else {
            let k = rng.below(seeds.len());
            mutate(&mut rng, &seeds[k], &seeds)
        };
        if catch_unwind(AssertUnwindSafe(|| decode_all(&input))).is_err() {
            panics.push(i);
        }
    }
    println!("fuzz requests: {n} inputs tried, {} panics", panics.len());
    assert!(panics.is_empty(), "panicking inputs: {panics:?}");
}
