//! `octofarm simulate`: measure per-row costs, simulate the farm over the master's own
//! scheduler, sweep policies and worker counts (tables + plot), and check the simulator
//! against real 1- and 2-worker farm runs.
//!
//! Owns: flag parsing and printing for those four subcommands. Must not touch: the
//! simulation itself ([`crate::simulate`]) or the scheduler.

use crate::commands::farm::Results;
use crate::simulate::{self, Network, RowCosts, SimConfig, plot, validate};
use octofarm_master::client;
use octofarm_master::job::TaskPolicy;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `octofarm simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// The simulate subcommand to run.
    #[command(subcommand)]
    pub command: SimCommand,
}

/// The simulate subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum SimCommand {
    /// Time every row of a scene on one thread and write the costs as JSON.
    Costs(CostsArgs),
    /// Simulate one farm (or a list of worker counts and policies) from a cost file.
    Run(RunArgs),
    /// The docs' sweep: EU against 1..1024 workers, every policy, LAN and WAN; Markdown + PNG.
    Sweep(SweepArgs),
    /// Real farm runs (1 and 2 workers by default) against the simulator.
    Validate(ValidateArgs),
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once('x').ok_or("size is WxH, e.g. 512x512")?;
    let p = |v: &str| v.parse::<u32>().ok().filter(|&n| n > 0).ok_or("bad size");
    Ok((p(w)?, p(h)?))
}

fn parse_list<T>(s: &str, f: impl Fn(&str) -> Result<T, String>) -> Result<Vec<T>, String> {
    s.split(',').map(|x| f(x.trim())).collect()
}

/// `simulate costs`.
#[derive(clap::Args, Debug)]
pub struct CostsArgs {
    /// The NFF scene.
    pub scene: PathBuf,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Time every N-th row only (the rows between take its cost).
    #[arg(long, default_value_t = 1)]
    pub row_step: u32,
    /// Where to write the JSON.
    #[arg(short, long)]
    pub out: PathBuf,
}

/// The master's side of the model, shared by `run` and `sweep`.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct MasterModel {
    /// How results travel, as `serve --results`: lz4 (the measured LZ4 size of each row,
    /// from the cost file), rgb8 (3 bytes a pixel), float (12 bytes a pixel).
    #[arg(long, value_enum, default_value_t = Results::Lz4)]
    pub results: Results,
    /// Master CPU time per message in microseconds (messages served one at a time);
    /// the default is what `docs/scaling.md` measured for `octofarm serve`.
    #[arg(long, default_value_t = MASTER_US_MEASURED)]
    pub master_us: f64,
    /// Master cores serving messages in parallel (the scheduler lock, ~5.5 % of the
    /// per-message time, is one at a time).
    #[arg(long, default_value_t = 1)]
    pub master_cores: usize,
    /// Rows a worker leases as one run of consecutive tasks, rendered and handed in
    /// together (as `octofarm-worker --run-rows`; 1 = one task a message).
    #[arg(long, default_value_t = octofarm_worker::DEFAULT_RUN_ROWS)]
    pub run_rows: u32,
}

/// Master CPU per result message measured on this machine (`docs/scaling.md`, "Master
/// cost per message").
pub const MASTER_US_MEASURED: f64 = 60.0;

impl MasterModel {
    fn apply(self, cfg: SimConfig) -> SimConfig {
        SimConfig {
            results: self.results.into(),
            master_service: Duration::from_secs_f64(self.master_us.max(0.0) * 1e-6),
            master_cores: self.master_cores.max(1),
            run_rows: self.run_rows.max(1),
            ..cfg
        }
    }
}

/// `simulate run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Per-row costs (from `simulate costs` or `simulate validate --costs-out`).
    #[arg(long)]
    pub costs: PathBuf,
    /// Resample the costs to this size (per-pixel cost kept).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Worker counts, comma-separated.
    #[arg(long, default_value = "1,2,4,8")]
    pub workers: String,
    /// Policies, comma-separated: rows:N, guided:K, segments, guided-segments:K.
    #[arg(long, default_value = "rows:1")]
    pub policy: String,
    /// One-way network latency in milliseconds.
    #[arg(long, default_value_t = 0.2)]
    pub latency_ms: f64,
    /// The master's link in Mbit/s (0 = unlimited).
    #[arg(long, default_value_t = 1000.0)]
    pub bandwidth_mbit: f64,
    /// Worker speeds spread uniformly over 1 ± this.
    #[arg(long, default_value_t = 0.0)]
    pub speed_spread: f64,
    /// Tasks each worker keeps queued ahead (the real worker: 1).
    #[arg(long, default_value_t = 1)]
    pub prefetch: usize,
    /// The master's side of the model: result encoding, CPU per message, cores, run length.
    #[command(flatten)]
    pub model: MasterModel,
}

/// `simulate sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// Cost files (one per scene), measured at any size.
    #[arg(long, required = true, num_args = 1..)]
    pub costs: Vec<PathBuf>,
    /// Image sizes to simulate each scene at.
    #[arg(long, default_value = "512x512,2048x2048")]
    pub sizes: String,
    /// Policies.
    #[arg(
        long,
        default_value = "rows:1,rows:8,guided:2,segments,guided-segments:2"
    )]
    pub policy: String,
    /// Worker counts.
    #[arg(long, default_value = "1,2,4,8,16,32,64,128,256,512,1024")]
    pub workers: String,
    /// Worker speed spread.
    #[arg(long, default_value_t = 0.0)]
    pub speed_spread: f64,
    /// The master's side of the model: result encoding, CPU per message, cores, run length.
    #[command(flatten)]
    pub model: MasterModel,
    /// Where the Markdown tables (`sweep.md`) and plots (`<scene>-<size>.png`) go.
    #[arg(long)]
    pub out_dir: PathBuf,
}

/// `simulate validate`.
#[derive(clap::Args, Debug)]
pub struct ValidateArgs {
    /// The NFF scene.
    pub scene: PathBuf,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Worker counts to run for real (one render thread each).
    #[arg(long, default_value = "1,2")]
    pub workers: String,
    /// The policy of the real master and the simulation.
    #[arg(long, default_value = "rows:1")]
    pub policy: String,
    /// Also write the first run's per-row costs (from its task records) here.
    #[arg(long)]
    pub costs_out: Option<PathBuf>,
    /// Print the first run's full job summary.
    #[arg(long)]
    pub summary: bool,
}

fn network(latency_ms: f64, mbit: f64) -> Network {
    Network {
        latency: Duration::from_secs_f64(latency_ms.max(0.0) / 1000.0),
        bandwidth_bps: if mbit > 0.0 {
            mbit * 1e6
        } else {
            f64::INFINITY
        },
    }
}

/// Run `octofarm simulate`.
pub fn run(a: &SimulateArgs) -> Result<(), String> {
    match &a.command {
        SimCommand::Costs(c) => {
            let costs = RowCosts::measure(
                &c.scene,
                &Default::default(),
                c.size.0,
                c.size.1,
                c.row_step,
            )?;
            std::fs::write(&c.out, costs.to_json()).map_err(|e| e.to_string())?;
            println!(
                "{}: {}x{}, T(1) = {:.3} s, rows {:.2}..{:.2} ms",
                costs.scene,
                costs.width,
                costs.height,
                costs.total(),
                costs.rows.iter().cloned().fold(f64::MAX, f64::min) * 1e3,
                costs.rows.iter().cloned().fold(0.0, f64::max) * 1e3
            );
            Ok(())
        }
        SimCommand::Run(r) => {
            let mut costs = RowCosts::load(&r.costs)?;
            if let Some((w, h)) = r.size {
                costs = costs.resample(w, h);
            }
            let net = network(r.latency_ms, r.bandwidth_mbit);
            println!("policy, workers, wall_s, eu_pct, master_eu_pct, tasks");
            for policy in parse_list(&r.policy, TaskPolicy::parse)? {
                for n in parse_list(&r.workers, |s| s.parse::<u32>().map_err(|e| e.to_string()))? {
                    let cfg = r.model.apply(SimConfig {
                        speed_spread: r.speed_spread,
                        prefetch: r.prefetch,
                        ..SimConfig::new(n, policy, net)
                    });
                    let s = simulate::simulate(&costs, &cfg);
                    println!(
                        "{policy}, {n}, {:.4}, {:.1}, {:.1}, {}",
                        s.wall.as_secs_f64(),
                        s.eu * 100.0,
                        s.master_eu * 100.0,
                        s.tasks
                    );
                }
            }
            Ok(())
        }
        SimCommand::Sweep(s) => sweep(s),
        SimCommand::Validate(v) => validate_cmd(v),
    }
}

fn sweep(s: &SweepArgs) -> Result<(), String> {
    let sizes = parse_list(&s.sizes, parse_size)?;
    let policies = parse_list(&s.policy, TaskPolicy::parse)?;
    let counts = parse_list(&s.workers, |x| x.parse::<u32>().map_err(|e| e.to_string()))?;
    std::fs::create_dir_all(&s.out_dir).map_err(|e| e.to_string())?;
    let mut md = String::new();
    for path in &s.costs {
        let base = RowCosts::load(path)?;
        let stem = std::path::Path::new(&base.scene)
            .file_stem()
            .map(|x| x.to_string_lossy().to_string())
            .unwrap_or_else(|| "scene".into());
        for &(w, h) in &sizes {
            let costs = base.resample(w, h);
            let mut panels = Vec::new();
            for (net_name, net) in [
                ("LAN 0.2 ms, 1 Gbit/s", Network::LAN),
                ("WAN 30 ms, 50 Mbit/s", Network::WAN),
            ] {
                let _ = writeln!(
                    md,
                    "\n#### {stem} {w}x{h}, {net_name} (T(1) = {:.2} s; results {:?}, master {} us a message on {} core(s), runs of up to {} rows)\n",
                    costs.total(),
                    s.model.results,
                    s.model.master_us,
                    s.model.master_cores,
                    s.model.run_rows
                );
                let _ = write!(md, "| policy |");
                for n in &counts {
                    let _ = write!(md, " {n} |");
                }
                let _ = write!(md, "\n|---|");
                for _ in &counts {
                    let _ = write!(md, "---:|");
                }
                md.push('\n');
                let mut lines = Vec::new();
                for &policy in &policies {
                    let _ = write!(md, "| {policy} |");
                    let mut pts = Vec::new();
                    for &n in &counts {
                        let cfg = s.model.apply(SimConfig {
                            speed_spread: s.speed_spread,
                            ..SimConfig::new(n, policy, net)
                        });
                        let r = simulate::simulate(&costs, &cfg);
                        let _ = write!(md, " {:.1} |", r.eu * 100.0);
                        pts.push((n, r.eu));
                    }
                    md.push('\n');
                    lines.push(plot::Line {
                        label: policy.to_string(),
                        points: pts,
                    });
                }
                panels.push(plot::Panel {
                    title: net_name.to_string(),
                    lines,
                });
            }
            let png = s.out_dir.join(format!("{stem}-{w}x{h}.png"));
            plot::draw(
                &png,
                &format!("{stem} {w}x{h}: simulated EU against workers"),
                &panels,
            )?;
            eprintln!("wrote {}", png.display());
        }
    }
    let out = s.out_dir.join("sweep.md");
    std::fs::write(&out, &md).map_err(|e| e.to_string())?;
    print!("{md}");
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn validate_cmd(v: &ValidateArgs) -> Result<(), String> {
    let policy = TaskPolicy::parse(&v.policy)?;
    let counts = parse_list(&v.workers, |x| {
        x.parse::<usize>().map_err(|e| e.to_string())
    })?;
    let settings = octofarm_shared::RenderSettings {
        width: Some(v.size.0),
        height: Some(v.size.1),
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new().map_err(|e| e.to_string())?;
    let mut jobs = Vec::new();
    for &n in &counts {
        let job = rt
            .block_on(validate::farm_run(&v.scene, &settings, n, policy))
            .map_err(|e| e.to_string())?;
        if v.summary && jobs.is_empty() {
            print!("{}", client::format_summary(&job));
        }
        jobs.push((n, job));
    }
    let costs = validate::costs_from_job(&jobs[0].1)?;
    if let Some(p) = &v.costs_out {
        std::fs::write(p, costs.to_json()).map_err(|e| e.to_string())?;
    }
    let t1 = costs.total();
    println!(
        "{} {}x{} {policy}: costs from the {}-worker run's task records, T(1) = {t1:.3} s",
        v.scene.display(),
        v.size.0,
        v.size.1,
        jobs[0].0
    );
    println!(
        "workers, measured_wall_s, measured_eu_pct (T(1)/(N*T(N))), master_eu_pct, mean_transfer_ms, sim_wall_s, sim_eu_pct, wall_error_pct (no overhead), sim_wall_s, sim_eu_pct, wall_error_pct (calibrated overhead)"
    );
    // Calibrate the per-task overhead on the first run: its wall minus its render time,
    // per task (on loopback the network itself is negligible; the overhead is the RPC and
    // encoding work competing for the same cores).
    let (n0, first) = (&jobs[0].0, &jobs[0].1);
    let s0 = first.summary.clone().unwrap_or_default();
    let overhead =
        ((s0.wall_us as f64 / 1e6) * *n0 as f64 - t1).max(0.0) / s0.tasks.len().max(1) as f64;
    println!(
        "per-task overhead calibrated on the {n0}-worker run: {:.3} ms",
        overhead * 1e3
    );
    for (n, job) in &jobs {
        let s = job.summary.clone().unwrap_or_default();
        let wall = s.wall_us as f64 / 1e6;
        let transfer = validate::mean_transfer(job);
        let mut out = format!(
            "{n}, {wall:.3}, {:.1}, {:.1}, {:.3}",
            t1 / (wall * *n as f64) * 100.0,
            s.effective_utilisation * 100.0,
            transfer * 1e3
        );
        for task_overhead in [0.0, overhead] {
            let cfg = SimConfig {
                task_overhead: Duration::from_secs_f64(task_overhead),
                // The real workers' runs.
                run_rows: octofarm_worker::DEFAULT_RUN_ROWS,
                ..SimConfig::new(*n as u32, policy, Network::IDEAL)
            };
            let sim = simulate::simulate(&costs, &cfg);
            let sw = sim.wall.as_secs_f64();
            let _ = write!(
                out,
                ", {sw:.3}, {:.1}, {:+.1}",
                sim.eu * 100.0,
                (sw - wall) / wall * 100.0
            );
        }
        println!("{out}");
    }
    Ok(())
}
