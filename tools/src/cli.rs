//! Argument parsing and dispatch of the `qpick` subcommands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ipc_types::config::Config;
use ipc_types::messages::ProcessKind;

use crate::bench;
use crate::supervisor::{self, SupervisorOptions};

#[derive(Parser, Debug)]
#[command(
    name = "qpick",
    version,
    about = "Self-supervised UR5 pick-and-place: supervisor and tools"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Start every process of a deployment and watch it until Ctrl-C.
    Run {
        #[command(flatten)]
        deployment: DeploymentArgs,
        /// Leave this process out so that an external driver takes its place (repeatable).
        #[arg(long, value_name = "PROCESS")]
        external: Vec<String>,
        /// Start only these processes (repeatable), e.g. `--only sim-server`.
        #[arg(long, value_name = "PROCESS")]
        only: Vec<String>,
        /// Directory of the per-process logs (default runs/logs/<prefix>).
        #[arg(long)]
        log_dir: Option<PathBuf>,
    },
    /// Validate a config file: unknown keys and out-of-range values are named with their line.
    Check {
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
        /// Print every knob with its default value (TOML) instead of checking a file.
        #[arg(long)]
        print_defaults: bool,
    },
    /// Run the benchmark suite and print each figure beside its baseline.
    Bench {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// Fewer samples (for smoke tests).
        #[arg(long)]
        quick: bool,
        /// Also time the densenet121 backbone (seconds per sample on a CPU).
        #[arg(long)]
        full: bool,
        /// Only these groups (repeatable): ipc, sim, controller, perception, fcn, training.
        #[arg(long, value_enum)]
        only: Vec<bench::Group>,
    },
    /// The servo loop in realtime mode while training runs on the same cores: starts
    /// `qpick train` with CONFIG (clock.mode = "realtime"), profiles it for DURATION, stops it,
    /// and reports tick jitter, missed ticks and late commands.
    BenchRealtime {
        #[arg(long)]
        config: PathBuf,
        #[arg(long, default_value = "10m", value_parser = crate::profile::parse_duration)]
        duration: std::time::Duration,
        /// Keep the training session here (a temporary one otherwise).
        #[arg(long)]
        session: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Attach to a running deployment and report per-stage and servo-loop latencies.
    /// Attach the viewer to a running deployment (`qpick run`) until Ctrl-C or --duration:
    /// live to the Foxglove app and/or recorded to MCAP.
    View {
        #[command(flatten)]
        deployment: DeploymentArgs,
        /// Stop after this long (e.g. 60s, 2m); default: until Ctrl-C.
        #[arg(long, value_parser = crate::profile::parse_duration)]
        duration: Option<std::time::Duration>,
        #[command(flatten)]
        view: ViewerArgs,
    },
    Profile {
        #[command(flatten)]
        deployment: DeploymentArgs,
        /// How long to listen, e.g. 60s, 500ms, 2m.
        #[arg(long, default_value = "60s", value_parser = crate::profile::parse_duration)]
        duration: std::time::Duration,
        #[arg(long)]
        json: bool,
        /// Also write the table as CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write a Chrome trace (chrome://tracing, Perfetto) of the most recent frames.
        #[arg(long)]
        trace: Option<PathBuf>,
    },
    /// Check an implementation of the robot and camera services (the hardware seam).
    /// Nothing else may command the robot meanwhile: start it with `qpick run --only sim-server`.
    Conformance {
        #[command(flatten)]
        deployment: DeploymentArgs,
        #[arg(long)]
        json: bool,
    },
    /// Record camera frames from a running deployment (for the replay driver).
    RecordFrames {
        #[command(flatten)]
        deployment: DeploymentArgs,
        #[arg(long, default_value_t = 5)]
        count: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Hardware-style drivers that implement the robot/camera seam in place of sim-server.
    Driver {
        #[command(subcommand)]
        driver: DriverCmd,
    },
    /// Train the grasp Q-network by self-supervised trial and error through the real processes.
    Train(TrainArgs),
    /// Plot a training session: grasp success over iterations (PNG in <session>/plots).
    Plot {
        /// A training session (its curve and Q-map overlay into SESSION/plots/).
        #[arg(long, required_unless_present = "training_log")]
        session: Option<PathBuf>,
        /// A training log (`training.csv`, e.g. models/qpick-light.training.csv): print its
        /// figures and write its curve beside it. Repeat it for several seeds of one recipe:
        /// each log's figures and their mean, spread and median.
        #[arg(long, conflicts_with = "session")]
        training_log: Vec<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Robot time per grasp-and-place and objects placed per robot hour, from a session's
    /// transitions log (or any `transitions.jsonl`), or from `qpick eval` results.
    CycleTime {
        #[arg(long, required_unless_present_any = ["transitions", "eval"])]
        session: Option<PathBuf>,
        #[arg(long, conflicts_with_all = ["session", "eval"])]
        transitions: Option<PathBuf>,
        /// `qpick eval` results (DIR/results.jsonl): robot time per placed object.
        #[arg(long, conflicts_with = "session")]
        eval: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Copy a session's latest checkpoint into models/ with its training log
    /// (NAME.training.csv) and a model card whose figures are computed from that log.
    Ship {
        #[arg(long)]
        session: PathBuf,
        #[arg(long)]
        name: String,
        #[arg(long, default_value = "models")]
        out: PathBuf,
        /// Ship the uniform mean of the last K kept checkpoints (`checkpoints/iter_*`; weights
        /// and BatchNorm statistics) in place of the latest one.
        #[arg(long, default_value_t = 1)]
        average_last: usize,
    },
    /// Table I per class, as markdown, from `qpick eval --json` outputs (suite = file stem).
    Report {
        #[arg(long, num_args = 1.., required = true)]
        eval: Vec<PathBuf>,
        /// The files are seeds of one recipe on one suite: per class, each seed's grasp and
        /// completion rates and their mean ± sd and range.
        #[arg(long)]
        seeds: bool,
        /// With --seeds: another policy's results on the same suite, for its grasp rate and
        /// the seeds' mean minus it.
        #[arg(long, requires = "seeds")]
        baseline: Option<PathBuf>,
    },
    /// Simulator tools: snapshots and scene suites.
    Sim {
        #[command(subcommand)]
        sim: SimCmd,
    },
    /// Evaluate a policy on scene files with the paper's protocol (Table I).
    Eval {
        /// Checkpoint (safetensors + JSON sidecar), e.g. models/qpick.safetensors.
        #[arg(long)]
        model: Option<PathBuf>,
        /// `paper` (scenes/paper), a directory of scene files, or one scene file.
        #[arg(long, default_value = "paper")]
        suite: String,
        #[arg(long, default_value_t = 5)]
        runs: u32,
        /// model | random | heuristic | oracle (sim-only ceiling: reads ground truth)
        #[arg(long, default_value = "model")]
        policy: String,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        run: EvalRunArgs,
    },
    /// Start everything, load the shipped model, clear a medium scene, print the metrics and
    /// write an animated GIF of the episode (each grasp marked in its outcome's colour).
    Demo {
        #[arg(long, default_value = "models/qpick.safetensors")]
        model: PathBuf,
        #[arg(long, default_value = "scenes/paper/medium-01.toml")]
        scene: PathBuf,
        #[command(flatten)]
        run: EvalRunArgs,
    },
    /// Internal: the echo process of the IPC benchmark.
    #[command(name = "__bench-echo", hide = true)]
    BenchEcho {
        #[arg(long)]
        prefix: String,
    },
}

/// `qpick train`'s flags.
#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// Session directory: holds config, transitions, heightmaps, checkpoints, metrics, logs.
    #[arg(long)]
    pub session: PathBuf,
    /// Base config of a new session (a resumed session keeps its own).
    #[arg(long, default_value = "configs/sim.toml")]
    pub config: PathBuf,
    /// Total iterations of the session (on --resume: the new total).
    #[arg(long, default_value_t = 3000)]
    pub iterations: u64,
    /// Continue the session exactly where it stopped.
    #[arg(long)]
    pub resume: bool,
    /// Ablation: colour only.
    #[arg(long)]
    pub no_depth: bool,
    /// Ablation: no experience replay.
    #[arg(long)]
    pub no_replay: bool,
    /// Ablation: densenet121 backbone from fresh weights.
    #[arg(long)]
    pub no_pretrain: bool,
    /// Push-and-grasp agent: a push Q-map head beside the grasp head (model.push = true).
    #[arg(long, conflicts_with = "no_push")]
    pub push: bool,
    /// Grasp-only agent (model.push = false), whatever the base config says.
    #[arg(long)]
    pub no_push: bool,
    /// densenet121 with ImageNet weights (model.pretrained_weights must exist).
    #[arg(long, conflicts_with = "no_pretrain")]
    pub pretrained: bool,
    /// No progress bar (logs only).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub view: ViewerArgs,
}

impl TrainArgs {
    fn options(self) -> Result<crate::train::TrainOptions> {
        Ok(crate::train::TrainOptions {
            viewer: self.view.options(None)?,
            session: self.session,
            base_config: self.config,
            iterations: self.iterations,
            resume: self.resume,
            no_depth: self.no_depth,
            no_replay: self.no_replay,
            no_pretrain: self.no_pretrain,
            pretrained: self.pretrained,
            push: match (self.push, self.no_push) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
            progress: !self.quiet,
        })
    }
}

/// The config file and the deployment to start or attach to.
#[derive(clap::Args, Debug, Clone)]
pub struct DeploymentArgs {
    #[arg(long, default_value = "configs/sim.toml")]
    pub config: PathBuf,
    /// Override `deployment.prefix` (the deployment to start or attach to).
    #[arg(long)]
    pub prefix: Option<String>,
}

impl DeploymentArgs {
    /// The config, with `--prefix` applied.
    pub fn load(&self) -> Result<Config> {
        load_config(&self.config, self.prefix.as_deref())
    }
}

/// What `eval` and `demo` run with and where they write.
#[derive(clap::Args, Debug, Clone)]
pub struct EvalRunArgs {
    #[arg(long, default_value = "configs/sim.toml")]
    pub config: PathBuf,
    /// Where results and logs go (`demo`: the GIF too). Default runs/eval/<policy>-<pid>
    /// (eval), runs/demo-<pid> (demo).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub view: ViewerArgs,
}

/// The viewer's flags, shared by `train`, `eval` and `demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewerArgs {
    /// Serve the run live to the Foxglove app (Open connection → Foxglove WebSocket,
    /// ws://127.0.0.1:PORT).
    #[arg(long)]
    pub viewer: bool,
    #[arg(long, value_name = "PORT", default_value_t = crate::viewer::DEFAULT_LIVE_PORT)]
    pub viewer_port: u16,
    /// Record the run to an MCAP file (opens in Foxglove unchanged).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Log every rotation's Q-map, not only the chosen one.
    #[arg(long)]
    pub all_rotations: bool,
    /// Images (camera, point cloud, heightmaps, Q-maps) for every Nth camera frame only;
    /// actions, transitions and robot state always.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub record_every: u64,
}

impl ViewerArgs {
    pub fn options(&self, gif: Option<PathBuf>) -> Result<crate::viewer::ViewerOptions> {
        if self.record_every == 0 {
            anyhow::bail!("--record-every 0: expected a frame count of at least 1");
        }
        if let Some(dir) = self.record.as_ref().and_then(|p| p.parent()) {
            if !dir.as_os_str().is_empty() && !dir.is_dir() {
                anyhow::bail!(
                    "--record {}: the directory {} does not exist",
                    self.record
                        .as_ref()
                        .map_or(String::new(), |p| p.display().to_string()),
                    dir.display()
                );
            }
        }
        Ok(crate::viewer::ViewerOptions {
            record: self.record.clone(),
            live_port: self.viewer.then_some(self.viewer_port),
            gif,
            all_rotations: self.all_rotations,
            image_every: self.record_every,
        })
    }
}

#[derive(Subcommand, Debug)]
pub enum DriverCmd {
    /// Recorded frames + a kinematic arm emulator with latency, jitter and dropped frames.
    Replay {
        #[command(flatten)]
        deployment: DeploymentArgs,
        /// A recording made by `qpick record-frames`.
        #[arg(long)]
        frames: PathBuf,
        #[arg(long, default_value_t = 1)]
        latency_ticks: usize,
        #[arg(long, default_value_t = 0.5)]
        jitter_ms: f64,
        #[arg(long, default_value_t = 0.0)]
        drop_frames: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Subcommand, Debug)]
pub enum SimCmd {
    /// Render a scene file and write colour and 16-bit depth (mm) PNGs.
    Snapshot {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
    },
    /// Generate an evaluation suite: `--per-class` scene files per density (sparse, medium,
    /// dense; packed: its one class), settled in the simulator.
    GenerateSuite {
        /// paper (scenes/paper, 3 per class) | flat (blocks lying flat at random yaw; dense a
        /// training-style pile of 20) | tilted (the same, dropped at random roll, pitch, yaw)
        /// | packed (2–4 clusters of 3–6 blocks pressed together side by side, 12–20 in all)
        #[arg(long, default_value = "paper")]
        kind: String,
        /// Output directory (default scenes/<kind>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// First seed (default: paper 9000000, flat 9100000, tilted 9200000, packed 9300000;
        /// training resets use controller.seed + iteration, far below).
        #[arg(long)]
        seed_base: Option<u64>,
        /// Scenes per density (default: paper 3, flat, tilted and packed 5).
        #[arg(long)]
        per_class: Option<u32>,
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
    },
}

fn parse_processes(names: &[String], flag: &str) -> Result<Vec<ProcessKind>> {
    names
        .iter()
        .map(|n| {
            ProcessKind::from_name(n).with_context(|| {
                format!(
                    "--{flag} {n:?}: unknown process; expected one of {}",
                    ProcessKind::ALL.map(|k| k.name()).join(", ")
                )
            })
        })
        .collect()
}

/// Prints a command's result as pretty JSON (`--json`) or as its human-readable table.
fn emit<T: serde::Serialize + ?Sized>(
    json: bool,
    value: &T,
    table: impl Fn(&T) -> String,
) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(value)?);
    } else {
        print!("{}", table(value));
    }
    Ok(())
}

/// Loads a config (with `--prefix` applied), naming the file in errors.
pub fn load_config(path: &Path, prefix: Option<&str>) -> Result<Config> {
    let mut config = Config::load(path)?;
    if let Some(p) = prefix {
        ipc_types::services::validate_prefix(p)?;
        config.deployment.prefix = p.to_string();
    }
    Ok(config)
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Run {
            deployment,
            external,
            only,
            log_dir,
        } => {
            let cfg = deployment.load()?;
            let log_dir =
                log_dir.unwrap_or_else(|| PathBuf::from("runs/logs").join(&cfg.deployment.prefix));
            let opts = SupervisorOptions {
                config_path: deployment.config,
                external: parse_processes(&external, "external")?,
                only: parse_processes(&only, "only")?,
                bin_dir: supervisor::default_bin_dir()?,
                log_dir,
                primary: None,
                config: cfg,
            };
            supervisor::run(&opts)
        }
        Cmd::Check {
            print_defaults: true,
            ..
        } => {
            print!("{}", toml::to_string(&Config::default())?);
            Ok(())
        }
        Cmd::Check { config, .. } => {
            load_config(&config, None)?;
            println!("{}: ok", config.display());
            Ok(())
        }
        Cmd::Bench {
            json,
            quick,
            full,
            only,
        } => {
            let rows = bench::run_suite(quick, full, &only)?;
            emit(json, rows.as_slice(), bench::format_table)
        }
        Cmd::BenchRealtime {
            config,
            duration,
            session,
            json,
        } => {
            let report =
                crate::realtime_bench::bench_realtime(&config, duration, session.as_deref())?;
            emit(json, &report, crate::realtime_bench::format_report)
        }
        Cmd::View {
            deployment,
            duration,
            view,
        } => {
            let cfg = deployment.load()?;
            let options = view.options(None)?;
            anyhow::ensure!(
                options.wanted(),
                "qpick view: nothing to do: pass --viewer (live) and/or --record FILE"
            );
            let viewer = crate::viewer::Viewer::start(&cfg.deployment.prefix, &cfg, options)?;
            let deadline = duration.map(|d| std::time::Instant::now() + d);
            // The viewer's bus notices Ctrl-C / SIGTERM and ends its thread.
            while deadline.is_none_or(|d| std::time::Instant::now() < d) && viewer.is_running() {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            let s = viewer.finish()?;
            println!("{}", serde_json::to_string_pretty(&s)?);
            Ok(())
        }
        Cmd::Profile {
            deployment,
            duration,
            json,
            csv,
            trace,
        } => {
            let cfg = deployment.load()?;
            let report =
                crate::profile::profile(&cfg.deployment.prefix, duration, trace.as_deref())?;
            if let Some(path) = csv {
                crate::profile::write_csv(&report, &path)?;
            }
            emit(json, &report, crate::profile::format_report)
        }
        Cmd::Conformance { deployment, json } => {
            let cfg = deployment.load()?;
            let results = crate::conformance::run(&cfg)?;
            emit(json, results.as_slice(), crate::conformance::format_results)?;
            let failed = results.iter().filter(|r| !r.passed).count();
            if failed > 0 {
                anyhow::bail!("{failed} of {} conformance checks failed", results.len());
            }
            Ok(())
        }
        Cmd::RecordFrames {
            deployment,
            count,
            out,
        } => {
            let cfg = deployment.load()?;
            crate::replay_driver::record_frames(&cfg, count, &out)?;
            println!("recorded {count} frames in {}", out.display());
            Ok(())
        }
        Cmd::Driver {
            driver:
                DriverCmd::Replay {
                    deployment,
                    frames,
                    latency_ticks,
                    jitter_ms,
                    drop_frames,
                    seed,
                },
        } => {
            let cfg = deployment.load()?;
            if !(0.0..=1.0).contains(&drop_frames) {
                anyhow::bail!("--drop-frames {drop_frames}: expected a probability in [0, 1]");
            }
            crate::replay_driver::run(
                &cfg,
                &crate::replay_driver::ReplayOptions {
                    frames_dir: frames,
                    latency_ticks,
                    jitter_ms,
                    frame_drop_rate: drop_frames,
                    seed,
                },
            )
        }
        Cmd::Train(args) => crate::train::train(&args.options()?),
        Cmd::Report {
            eval,
            seeds,
            baseline,
        } => {
            let files = crate::report::read(&eval)?;
            let baseline = match baseline {
                Some(b) => crate::report::read(std::slice::from_ref(&b))?.pop(),
                None => None,
            };
            match seeds {
                true => print!("{}", crate::report::seeds_table(&files, baseline.as_ref())),
                false => print!("{}", crate::report::table(&files)),
            }
            Ok(())
        }
        Cmd::Ship {
            session,
            name,
            out,
            average_last,
        } => {
            for p in crate::ship::ship(&session, &name, &out, average_last)? {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Cmd::CycleTime {
            session,
            transitions,
            eval,
            json,
        } => {
            use ipc_types::records::transition::{read_transitions, TRANSITIONS_FILE};
            if let Some(path) = eval {
                use ipc_types::records::{eval_result::read_results, BadLine};
                let runs = read_results(&path, BadLine::Fail)?;
                anyhow::ensure!(!runs.is_empty(), "{}: no evaluation runs", path.display());
                let c = crate::cycle_time::eval_cycle_time(&runs);
                return emit(json, &c, crate::cycle_time::format_eval);
            }
            let path = match (transitions, session) {
                (Some(t), _) => t,
                (None, Some(s)) => s.join(TRANSITIONS_FILE),
                (None, None) => anyhow::bail!("--session or --transitions"),
            };
            let records = read_transitions(&path)?;
            anyhow::ensure!(!records.is_empty(), "{}: no transitions", path.display());
            let c = crate::cycle_time::cycle_time(&records);
            emit(json, &c, crate::cycle_time::format)
        }
        Cmd::Plot {
            session,
            training_log,
            json,
        } => {
            if training_log.len() > 1 {
                let mut logs = Vec::new();
                for log in &training_log {
                    let rows = ipc_types::records::training_log::read_training_csv(log)?;
                    anyhow::ensure!(
                        !rows.is_empty(),
                        "{}: the training log holds no rows",
                        log.display()
                    );
                    logs.push((
                        log.display().to_string(),
                        crate::training_log::figures(&rows),
                    ));
                }
                let summary = crate::training_log::seed_summary(logs);
                return emit(json, &summary, crate::training_log::format_seed_summary);
            }
            if let Some(log) = training_log.first() {
                let (figures, png) = crate::plot::plot_training_log(log)?;
                emit(json, &figures, crate::training_log::format_figures)?;
                if !json {
                    println!("wrote {}", png.display());
                }
                return Ok(());
            }
            let session = session.context("--session or --training-log")?;
            for p in crate::plot::plot_session(&session)? {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Cmd::Sim {
            sim: SimCmd::Snapshot { scene, out, config },
        } => {
            let cfg = load_config(&config, None)?;
            let (color, depth) = sim_server::snapshot(&cfg, &scene, &out)?;
            println!("wrote {} and {}", color.display(), depth.display());
            Ok(())
        }
        Cmd::Sim {
            sim:
                SimCmd::GenerateSuite {
                    kind,
                    out,
                    seed_base,
                    per_class,
                    config,
                },
        } => {
            use crate::scenes::SuiteKind;
            let kind = SuiteKind::from_name(&kind).with_context(|| {
                format!(
                    "--kind {kind:?}: expected one of {}",
                    SuiteKind::ALL.map(|k| k.name()).join(", ")
                )
            })?;
            let out = out.unwrap_or_else(|| PathBuf::from(format!("scenes/{}", kind.name())));
            let seed_base = seed_base.unwrap_or(kind.default_seed_base());
            let per_class = per_class.unwrap_or(kind.default_per_class());
            let mut command = format!(
                "qpick sim generate-suite --kind {} --out {} --seed-base {seed_base} --per-class {per_class}",
                kind.name(),
                out.display()
            );
            if config != Path::new("configs/sim.toml") {
                command.push_str(&format!(" --config {}", config.display()));
            }
            let cfg = load_config(&config, None)?;
            for (path, scene) in
                crate::scenes::generate_suite(&cfg, kind, &out, seed_base, per_class, &command)?
            {
                println!("wrote {} ({} objects)", path.display(), scene.objects.len());
            }
            Ok(())
        }
        Cmd::Eval {
            model,
            suite,
            runs,
            policy,
            json,
            run: EvalRunArgs { config, out, view },
        } => {
            let out_dir = out.unwrap_or_else(|| {
                PathBuf::from(format!("runs/eval/{policy}-{}", std::process::id()))
            });
            let summary = crate::eval::eval(&crate::eval::EvalOptions {
                config,
                model,
                suite,
                runs,
                policy,
                out_dir,
                viewer: view.options(None)?,
            })?;
            emit(json, &summary, crate::eval::format_table)
        }
        Cmd::Demo {
            model,
            scene,
            run: EvalRunArgs { config, out, view },
        } => {
            let out_dir =
                out.unwrap_or_else(|| PathBuf::from(format!("runs/demo-{}", std::process::id())));
            std::fs::create_dir_all(&out_dir)
                .with_context(|| format!("cannot create {}", out_dir.display()))?;
            let gif = out_dir.join("episode.gif");
            let (summary, viewed) = crate::eval::eval_viewed(&crate::eval::EvalOptions {
                config,
                model: Some(model),
                suite: scene.display().to_string(),
                runs: 1,
                policy: "model".into(),
                out_dir,
                viewer: view.options(Some(gif.clone()))?,
            })?;
            print!("{}", crate::eval::format_table(&summary));
            if let Some(v) = viewed {
                println!(
                    "wrote {} ({} camera frames, {} grasps marked: green placed, amber held then lost, orange touched, red missed, grey unexecutable; {} pushes in blue, from the dot)",
                    gif.display(),
                    v.gif_frames,
                    v.gif_grasps_marked,
                    v.gif_pushes_marked
                );
            }
            Ok(())
        }
        Cmd::BenchEcho { prefix } => bench::bench_echo(&prefix),
    }
}

pub fn main() -> ExitCode {
    ipc_types::process::start("warn");
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("qpick: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
