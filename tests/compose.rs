//! The farm in containers, end to end: the images of `docker/build-images.sh` (from the
//! release binaries this `cargo test` run built), the repository's `docker-compose.yml` with
//! a master and three workers, jobs submitted from the host with `octofarm submit --wait`,
//! progress and per-worker rows read through the master's `GetJob` RPC.
//!
//! Skipped (and passing) where no Docker engine answers, unless `OCTOFARM_REQUIRE_DOCKER=1`
//! (`.ci/run` sets it). Tears down its compose project, images and files however it ends.

mod common;
#[path = "common/docker.rs"]
mod docker;

use docker::{PROJECT_PREFIX, Project};
use octofarm_master::client::{self, JobClient};
use octofarm_proto::v1;
use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Longest any one job, reference render or awaited event may take.
const TIMEOUT: Duration = Duration::from_secs(120);

/// The master's lease timeout in the test (seconds): short, so a cut-off worker's leases
/// expire quickly.
const LEASE_TIMEOUT: &str = "2";

/// About 2 s on three one-thread workers.
const QUICK: &[&str] = &["--size", "128x128", "--spp", "64"];
/// About 5 s on three one-thread workers: time to act in mid-job.
const LONG: &[&str] = &["--size", "128x128", "--spp", "128"];
/// A thesis scene, about 1 s.
const THESIS: &[&str] = &["--size", "256x256", "--spp", "16"];

const BALLS: &str = "spd/balls-3.nff";
const TABLE5: &str = "thesis/table5-100sph.nff";

/// A master and three workers from docker-compose.yml: every job byte-identical to
/// `render --local`, every worker shares a job, a worker cut off the network mid-job loses
/// its leases and the others finish, the reconnected worker takes work again, and a worker
/// killed mid-job costs nothing but time.
#[test]
fn compose_farm_identical_through_kill_and_partition() {
    let Some(cli) = docker::docker_or_skip("compose_farm_identical_through_kill_and_partition")
    else {
        return;
    };
    let clock = Clock(Instant::now());
    let pid = std::process::id();
    let tag = format!("test-{pid}");
    docker::reap_stale_projects(&cli);

    // Images from the binaries already built; removed at the end, after the project.
    let _images = Images(tag.clone());
    docker::build_images(&tag);
    clock.say(&format!(
        "built octofarm-master:{tag} and octofarm-worker:{tag}"
    ));

    let mut project = Project::new(
        cli,
        &format!("{PROJECT_PREFIX}{pid}"),
        &[
            ("OCTOFARM_IMAGE_TAG", tag.as_str()),
            ("OCTOFARM_PUBLISH", "127.0.0.1:"),
            ("OCTOFARM_LEASE_TIMEOUT", LEASE_TIMEOUT),
            ("OCTOFARM_ROWS_PER_TASK", "1"),
            ("OCTOFARM_THREADS", "1"),
        ],
    );
    project.unset("OCTOFARM_NAME");
    project.up(3);
    let master = project.containers("master");
    assert_eq!(master.len(), 1, "one master container");
    assert_eq!(
        docker::docker(&[
            "inspect",
            "--format",
            "{{.State.Health.Status}}",
            &master[0]
        ]),
        "healthy",
        "compose starts the workers only once the master's health check passes"
    );
    let workers = project.containers("worker");
    assert_eq!(workers.len(), 3, "three worker containers: {workers:?}");
    let names: Vec<String> = workers.iter().map(|id| hostname(id)).collect();
    let url = format!("http://{}", project.port("master", 50051));
    clock.say(&format!("up: master at {url}, workers {names:?}"));

    let farm = Farm::new(&url, &format!("octofarm-compose-{pid}"));

    // 1. Identical images, and every worker did part of the job (names = host names).
    let quick_ref = farm.reference(BALLS, QUICK);
    let job = farm.submit(BALLS, QUICK).finish(&farm);
    farm.assert_identical(&job, &quick_ref);
    let rows = rows_by_name(&job);
    for name in &names {
        assert!(
            rows.iter().any(|(n, r)| n == name && *r > 0),
            "worker {name} did no part of job {}: {rows:?}",
            job.job_id
        );
    }
    assert_eq!(rows.len(), 3, "exactly the three workers: {rows:?}");
    clock.say(&format!("balls-3 {QUICK:?}: identical, rows {rows:?}"));

    let thesis_ref = farm.reference(TABLE5, THESIS);
    let job = farm.submit(TABLE5, THESIS).finish(&farm);
    farm.assert_identical(&job, &thesis_ref);
    clock.say(&format!(
        "table5-100sph {THESIS:?}: identical, rows {:?}",
        rows_by_name(&job)
    ));

    // 2. A worker cut off the network mid-job: its leases expire, the others finish.
    let long_ref = farm.reference(BALLS, LONG);
    let (cut, cut_name) = (&workers[0], &names[0]);
    let network = network_of(cut);
    let sub = farm.submit(BALLS, LONG);
    let before = farm.poll(sub.job_id, "mid-job, the victim working", |j| {
        mid_job(j) && j.rows_done >= j.rows_total / 10 && rows_of(j, cut_name) > 0
    });
    docker::docker(&["network", "disconnect", &network, cut]);
    clock.say(&format!(
        "disconnected {cut_name} at {}/{} rows",
        before.rows_done, before.rows_total
    ));
    let job = sub.finish(&farm);
    farm.assert_identical(&job, &long_ref);
    let summary = job.summary.clone().unwrap_or_default();
    assert!(
        summary.expired_leases >= 1,
        "the cut-off worker's leases expired: {summary:?}"
    );
    for name in names.iter().filter(|n| *n != cut_name) {
        assert!(
            rows_of(&job, name) > rows_of(&before, name),
            "worker {name} kept working after the partition"
        );
    }
    clock.say(&format!(
        "partition: identical, {} expired leases, rows {:?}",
        summary.expired_leases,
        rows_by_name(&job)
    ));

    // 3. Reconnected, it takes work again (in one of a few following jobs: its stalled
    // connection first has to notice the network is back).
    docker::docker(&["network", "connect", &network, cut]);
    let mut rejoined = false;
    for attempt in 1..=4 {
        let job = farm.submit(BALLS, QUICK).finish(&farm);
        farm.assert_identical(&job, &quick_ref);
        clock.say(&format!(
            "after reconnect, job {attempt}: identical, rows {:?}",
            rows_by_name(&job)
        ));
        if rows_of(&job, cut_name) > 0 {
            rejoined = true;
            break;
        }
    }
    assert!(rejoined, "{cut_name} took no work after it was reconnected");

    // 4. A worker killed (SIGKILL) mid-job: the job still finishes, identical.
    let (killed, killed_name) = (&workers[1], &names[1]);
    let sub = farm.submit(BALLS, LONG);
    let before = farm.poll(sub.job_id, "mid-job, the victim working", |j| {
        mid_job(j) && j.rows_done >= j.rows_total / 10 && rows_of(j, killed_name) > 0
    });
    docker::docker(&["kill", killed]);
    clock.say(&format!(
        "killed {killed_name} at {}/{} rows",
        before.rows_done, before.rows_total
    ));
    let job = sub.finish(&farm);
    farm.assert_identical(&job, &long_ref);
    assert_eq!(
        docker::docker(&["inspect", "--format", "{{.State.Running}}", killed]),
        "false",
        "the killed worker stayed dead"
    );
    clock.say(&format!(
        "kill: identical, rows {:?}, expired leases {}",
        rows_by_name(&job),
        job.summary.as_ref().map_or(0, |s| s.expired_leases)
    ));

    project.down();
    clock.say("torn down");
}

/// True while a job is running with some but not all rows done.
fn mid_job(j: &v1::Job) -> bool {
    j.state() == v1::JobState::Running && j.rows_done > 0 && j.rows_done < j.rows_total
}

/// Rows each worker contributed, by name.
fn rows_by_name(job: &v1::Job) -> Vec<(String, u32)> {
    common::rows_by_name(job)
}

/// Rows of one worker name (summed, should it have registered twice).
fn rows_of(job: &v1::Job, name: &str) -> u32 {
    rows_by_name(job)
        .iter()
        .filter(|(n, _)| n == name)
        .map(|(_, r)| r)
        .sum()
}

/// A container's host name: the worker's name in job summaries when OCTOFARM_NAME is unset.
fn hostname(id: &str) -> String {
    docker::docker(&["inspect", "--format", "{{.Config.Hostname}}", id])
}

/// The (one) network a container is attached to.
fn network_of(id: &str) -> String {
    let nets = docker::docker(&[
        "inspect",
        "--format",
        "{{range $k, $v := .NetworkSettings.Networks}}{{$k}} {{end}}",
        id,
    ]);
    let nets: Vec<&str> = nets.split_whitespace().collect();
    assert_eq!(nets.len(), 1, "one network: {nets:?}");
    nets[0].to_string()
}

/// Seconds since the test started, printed with each step.
struct Clock(Instant);

impl Clock {
    fn say(&self, what: &str) {
        eprintln!("[compose {:>6.1} s] {what}", self.0.elapsed().as_secs_f64());
    }
}

/// Removes the test's image tags when the test ends, however it ends.
struct Images(String);

impl Drop for Images {
    fn drop(&mut self) {
        docker::remove_images(&self.0);
    }
}

/// The host side: the `octofarm` binary, a client of the master, a scratch directory
/// (kept when the test fails, for the images in it).
struct Farm {
    rt: tokio::runtime::Runtime,
    client: JobClient,
    url: String,
    octofarm: PathBuf,
    dir: PathBuf,
}

impl Farm {
    fn new(url: &str, dir_name: &str) -> Farm {
        let rt = tokio::runtime::Runtime::new().expect("tokio runtime");
        let client = rt
            .block_on(client::connect(url))
            .expect("the published master port answers");
        let dir = std::env::temp_dir().join(dir_name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch directory");
        Farm {
            rt,
            client,
            url: url.to_string(),
            octofarm: docker::binary("octofarm"),
            dir,
        }
    }

    fn file(&self, scene: &str, args: &[&str], what: &str) -> PathBuf {
        let stem = scene.replace(['/', '.'], "_");
        let key = args.join("").replace(['-', 'x'], "");
        self.dir.join(format!("{stem}-{key}-{what}.png"))
    }

    /// `octofarm render --local` of a shipped scene with these flags: the PNG bytes.
    fn reference(&self, scene: &str, args: &[&str]) -> Vec<u8> {
        let out = self.file(scene, args, "local");
        docker::run_ok(
            Command::new(&self.octofarm)
                .args(["render", "--local", "--quiet"])
                .args(args)
                .arg(common::scene(scene))
                .arg("-o")
                .arg(&out),
            TIMEOUT,
        );
        std::fs::read(&out).expect("reference image")
    }

    /// Start `octofarm submit --wait -o OUT` in the background; returns once the master
    /// has given the job its id.
    fn submit(&self, scene: &str, args: &[&str]) -> Submission {
        let out = unique(self.file(scene, args, "farm"));
        let mut child = Command::new(&self.octofarm)
            .args(["submit", "--master", &self.url, "--wait", "--quiet", "-o"])
            .arg(&out)
            .args(args)
            .arg(common::scene(scene))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("octofarm submit starts");
        let stderr = child.stderr.take().expect("stderr piped");
        let (tx, rx) = mpsc::channel::<String>();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut seen = Vec::new();
        let deadline = Instant::now() + TIMEOUT;
        let job_id = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    if let Some(id) = line.strip_prefix("job ").and_then(|s| s.parse().ok()) {
                        break id;
                    }
                    seen.push(line);
                }
                Err(_) => {
                    let _ = child.kill();
                    panic!("octofarm submit printed no job id; stderr: {seen:?}");
                }
            }
        };
        Submission {
            child: Some(child),
            job_id,
            stderr: rx,
            out,
        }
    }

    /// The job as the master's GetJob RPC reports it.
    fn job(&self, job_id: u64) -> v1::Job {
        let mut client = self.client.clone();
        self.rt
            .block_on(client.get_job(v1::GetJobRequest { job_id }))
            .expect("GetJob")
            .into_inner()
    }

    /// Poll GetJob until `pred` holds; fails if the job ends first or time runs out.
    fn poll(&self, job_id: u64, what: &str, pred: impl Fn(&v1::Job) -> bool) -> v1::Job {
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let job = self.job(job_id);
            if pred(&job) {
                return job;
            }
            assert!(
                !job.state().is_final(),
                "job {job_id} ended before {what}: {}",
                client::format_summary(&job)
            );
            assert!(
                Instant::now() < deadline,
                "no {what} within {TIMEOUT:?}: {}",
                client::format_summary(&job)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The job's image, written by `submit -o`, must be the reference's bytes.
    fn assert_identical(&self, job: &v1::Job, reference: &[u8]) {
        assert_eq!(
            job.state(),
            v1::JobState::Finished,
            "{}",
            client::format_summary(job)
        );
        let farm = std::fs::read(self.outputs(job.job_id)).expect("the submitted job's image");
        assert!(
            farm == reference,
            "job {} is not byte-identical to render --local ({} vs {} bytes; images in {})",
            job.job_id,
            farm.len(),
            reference.len(),
            self.dir.display()
        );
    }

    fn outputs(&self, job_id: u64) -> PathBuf {
        self.dir.join(format!("job-{job_id}.png"))
    }
}

impl Drop for Farm {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A path not yet taken (a counter suffix).
fn unique(path: PathBuf) -> PathBuf {
    let mut n = 0;
    loop {
        let p = path.with_extension(format!("{n}.png"));
        if !p.exists() {
            return p;
        }
        n += 1;
    }
}

/// A running `octofarm submit --wait`; killed if dropped unfinished.
struct Submission {
    child: Option<Child>,
    job_id: u64,
    stderr: mpsc::Receiver<String>,
    out: PathBuf,
}

impl Submission {
    /// Wait for `submit` to exit 0; the job as GetJob reports it. The image is kept as
    /// `job-<id>.png` in the scratch directory.
    fn finish(mut self, farm: &Farm) -> v1::Job {
        let mut child = self.child.take().expect("running");
        let status = docker::wait_bounded(&mut child, TIMEOUT);
        let mut summary = String::new();
        if let Some(mut out) = child.stdout.take() {
            let _ = out.read_to_string(&mut summary);
        }
        let errors: Vec<String> = self.stderr.try_iter().collect();
        eprint!("{summary}");
        assert!(
            status.is_some_and(|s| s.success()),
            "octofarm submit of job {} ended {status:?}; stderr: {errors:?}; summary:\n{summary}",
            self.job_id
        );
        std::fs::rename(&self.out, farm.outputs(self.job_id)).expect("submit wrote the image");
        farm.job(self.job_id)
    }
}

impl Drop for Submission {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
