//! Follow one camera frame through the four processes to a robot motion — the first file a
//! newcomer opens.
//!
//! ```text
//! cargo build --release --workspace
//! cargo run --release -p qpick-system-tests --example follow_one_frame
//! ```
//!
//! It starts `sim-server`, `perception`, `inference` and `controller` as separate processes on
//! a deployment prefix of its own (the shipped config and model, one greedy iteration,
//! learning off), and
//! listens on the bus beside them, as `qpick profile` does: each message of the first frame is
//! printed as it passes — trigger → frame → heightmap → proposal → servo commands → transition —
//! with the stage stamps it carries. Every process runs the stage runner of
//! `ipc_types::stage`; the handlers named below are each process's `stage.rs`.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::messages::{process_state, FrameView, Heartbeat, HeightmapView, ProcessKind};
use ipc_types::services;
use ipc_types::transport::{Bus, Receive};
use qpick_system_tests::{binary, scratch_dir, unique_prefix, workspace_root, write_config};

const STAGES: [&str; 4] = ["sim-server", "perception", "inference", "controller"];

fn main() -> Result<()> {
    let prefix = unique_prefix("follow");
    let dir = scratch_dir(&prefix)?;
    let config = write_config(
        &dir,
        &prefix,
        "[model]\ncheckpoint = \"models/qpick.safetensors\"\n\
         [controller]\niterations = 1\nmode = \"train\"\nepsilon_start = 0.0\nepsilon_end = 0.0\n\
         [learning]\nenabled = false\n",
    )?;
    // Listen first, so that nothing of the first frame passes unseen.
    let bus = Bus::open(&prefix, "follow-one-frame")?;
    let triggers = bus.inbox(&services::CAMERA_TRIGGER)?;
    let frames = bus.slice_inbox(&services::CAMERA_FRAME)?;
    let heightmaps = bus.slice_inbox(&services::HEIGHTMAP)?;
    let proposals = bus.slice_inbox(&services::PROPOSAL)?;
    let commands = bus.inbox(&services::SERVO_COMMAND)?;
    let transitions = bus.inbox(&services::TRANSITION)?;

    let heartbeats = bus.inbox(&services::HEARTBEAT)?;
    let mut children = Vec::new();
    // Whatever fails, every process started so far is stopped: a child left running would
    // hold this process's stdout open for whoever reads it to the end.
    let followed = start(&heartbeats, &config, &mut children).and_then(|()| {
        follow(
            &triggers,
            &frames,
            &heightmaps,
            &proposals,
            &commands,
            &transitions,
        )
    });
    stop(children);
    followed
}

/// Starts the four processes in `STAGES` order into `children`; the controller once the
/// pipeline is ready.
fn start(
    heartbeats: &impl Receive<Item = Heartbeat>,
    config: &std::path::Path,
    children: &mut Vec<Child>,
) -> Result<()> {
    for stage in STAGES {
        if stage == "controller" {
            // As the supervisor does: the robot program starts once the pipeline is ready, so
            // that its first frame is not lost to a stage still loading its model.
            wait_until_ready(heartbeats, &STAGES[..3])?;
        }
        let child = Command::new(binary(stage)?)
            .args(["--config".as_ref(), config.as_os_str()])
            .current_dir(workspace_root())
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start {stage}"))?;
        println!("started {stage:<10} pid {}", child.id());
        children.push(child);
    }
    Ok(())
}

fn follow(
    triggers: &impl Receive<Item = ipc_types::CameraTrigger>,
    frames: &impl Receive<Item = ipc_types::transport::SliceSample<ipc_types::FrameHeader>>,
    heightmaps: &impl Receive<Item = ipc_types::transport::SliceSample<ipc_types::HeightmapHeader>>,
    proposals: &impl Receive<Item = ipc_types::transport::SliceSample<ipc_types::ProposalHeader>>,
    commands: &impl Receive<Item = ipc_types::ServoCommand>,
    transitions: &impl Receive<Item = ipc_types::Transition>,
) -> Result<()> {
    let wait = Duration::from_secs(120);
    let trigger = triggers
        .receive_timeout(wait)?
        .context("no camera trigger: did the controller start?")?;
    println!(
        "1 controller  → camera/trigger       trigger {} (controller/src/ipc_env.rs observe)",
        trigger.trigger_id
    );
    let frame = loop {
        let s = frames.receive_timeout(wait)?.context("no camera frame")?;
        if s.user_header().trigger_id == trigger.trigger_id {
            break s;
        }
    };
    let view = FrameView::parse(frame.user_header(), frame.payload())?;
    let hits = view.depth_m.iter().filter(|d| **d > 0.0).count();
    println!(
        "2 sim-server  → camera/frame         frame {} {}×{} RGB-D, {hits} depth returns, rendered in {:.1} ms (sim-server/src/stage.rs triggers)",
        view.header.frame_id,
        view.layout.width,
        view.layout.height,
        ms(view.header.stamps.frame_published_ns, view.header.stamps.capture_ns),
    );
    let frame_id = view.header.frame_id;
    drop(frame);
    let hm = loop {
        let s = heightmaps.receive_timeout(wait)?.context("no heightmap")?;
        if s.user_header().source_frame_id == frame_id {
            break s;
        }
    };
    let hv = HeightmapView::parse(hm.user_header(), hm.payload())?;
    let occupied = hv.cells.depth.iter().filter(|h| **h > 0.005).count();
    println!(
        "3 perception  → perception/heightmap {}×{} cells of {} mm, {occupied} above 5 mm, {:.1} ms after the frame (perception/src/stage.rs)",
        hv.layout.rows,
        hv.layout.cols,
        hv.header.cell_m * 1e3,
        ms(hv.header.stamps.heightmap_published_ns, hv.header.stamps.frame_published_ns),
    );
    drop(hm);
    let proposal = loop {
        let s = proposals.receive_timeout(wait)?.context("no proposal")?;
        if s.user_header().source_frame_id == frame_id {
            break *s.user_header();
        }
    };
    println!(
        "4 inference   → inference/proposal   rotation {}/{} (yaw {:.0}°), cell ({}, {}), Q {:.3}, at ({:.3}, {:.3}, {:.3}) m, {:.1} ms after the heightmap (inference/src/stage.rs)",
        proposal.rotation_index,
        proposal.num_rotations,
        proposal.yaw_rad.to_degrees(),
        proposal.row,
        proposal.col,
        proposal.q,
        proposal.position_m[0],
        proposal.position_m[1],
        proposal.position_m[2],
        ms(proposal.stamps.qmaps_published_ns, proposal.stamps.heightmap_published_ns),
    );
    // The servo loop streams set-points from here on; the transition ends the iteration.
    let started = Instant::now();
    let mut first_tick = None;
    let mut count = 0u64;
    while started.elapsed() < wait {
        while let Some(c) = commands.receive()? {
            first_tick.get_or_insert(c.tick);
            count += 1;
        }
        if let Some(t) = transitions.receive()? {
            println!(
                "5 controller  → robot/command        {count} servo set-points seen from tick {} (controller/src/primitives.rs, servo.rs)",
                first_tick.unwrap_or(0)
            );
            println!(
                "6 controller  → learner/transition   iteration {}, reward {:.1}, action ({}, {}, {})",
                t.iteration, t.reward, t.action.rotation_index, t.action.row, t.action.col
            );
            return Ok(());
        }
        commands.wait_for_message(Duration::from_millis(50))?;
    }
    bail!("no transition within {wait:?}")
}

/// Waits until every stage in `stages` reports READY in its heartbeat.
fn wait_until_ready(heartbeats: &impl Receive<Item = Heartbeat>, stages: &[&str]) -> Result<()> {
    let mut ready = std::collections::BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    while ready.len() < stages.len() {
        if Instant::now() > deadline {
            bail!("not ready within 120 s: {stages:?} (ready: {ready:?})");
        }
        if let Some(beat) = heartbeats.receive_timeout(Duration::from_millis(200))? {
            let name = ProcessKind::from_code(beat.process).map(ProcessKind::name);
            if let Some(name) = name.filter(|n| stages.contains(n)) {
                if beat.state == process_state::READY && ready.insert(name) {
                    println!("ready   {name}");
                }
            }
        }
    }
    Ok(())
}

fn ms(later_ns: u64, earlier_ns: u64) -> f64 {
    later_ns.saturating_sub(earlier_ns) as f64 / 1e6
}

/// SIGTERM, as the supervisor stops a deployment; every process leaves cleanly.
fn stop(children: Vec<Child>) {
    for child in &children {
        // SAFETY: kill(2) on our own child's pid has no memory effects.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    }
    for (mut child, stage) in children.into_iter().zip(STAGES) {
        match child.wait() {
            Ok(status) => println!("stopped {stage:<10} {status}"),
            Err(e) => eprintln!("{stage}: {e}"),
        }
    }
}
