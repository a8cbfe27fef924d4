//! The viewer: a passive subscriber on a deployment's bus (as `qpick profile` is) that logs
//! what the robot sees, decides and does to Foxglove sinks — an MCAP recording (`--record`),
//! the live WebSocket server the Foxglove app connects to (`--viewer`) — and, for `qpick
//! demo`, an animated GIF of the episode. It runs on its own thread of the `qpick` process,
//! off the stages' hot path: the topics overwrite their oldest samples, so a slow viewer
//! loses samples and never holds a stage up.

pub mod episode_gif;
pub mod qmap_image;
pub mod recorder;
pub mod scene;

use ipc_types::Receive;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::taps::Taps;
use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::CallbackProgression;
use ipc_types::config::Config;
use ipc_types::messages::{FrameView, HeightmapView};
use ipc_types::transport::{bytes_as_f32, Bus};

pub use recorder::{RecordOptions, StreamCounts};

/// The Foxglove WebSocket port (the Foxglove app's default).
pub const DEFAULT_LIVE_PORT: u16 = 8765;

/// Where the viewer sends what it logs.
#[derive(Debug, Clone, Default)]
pub struct ViewerOptions {
    /// An MCAP file (opens in Foxglove unchanged).
    pub record: Option<PathBuf>,
    /// Serve the live WebSocket on 127.0.0.1 at this port.
    pub live_port: Option<u16>,
    /// An animated GIF of the episode from the camera.
    pub gif: Option<PathBuf>,
    pub all_rotations: bool,
    /// Images every Nth camera frame (1 = all).
    pub image_every: u64,
}

impl ViewerOptions {
    /// Whether anything is asked for at all.
    pub fn wanted(&self) -> bool {
        self.record.is_some() || self.live_port.is_some() || self.gif.is_some()
    }
}

/// What the viewer logged.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ViewerSummary {
    pub counts: StreamCounts,
    pub recording: Option<PathBuf>,
    pub gif: Option<PathBuf>,
    pub gif_frames: usize,
    pub gif_grasps_marked: usize,
    pub gif_pushes_marked: usize,
}

/// A running viewer; [`Viewer::finish`] stops it and closes its sinks.
pub struct Viewer {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<ViewerSummary>>>,
}

impl Viewer {
    /// Attaches to the deployment `prefix` (its services are opened or created with their
    /// QoS) and returns once every subscription exists.
    pub fn start(prefix: &str, config: &Config, options: ViewerOptions) -> Result<Viewer> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let (prefix, config, stop) = (prefix.to_string(), config.clone(), Arc::clone(&stop));
            std::thread::Builder::new()
                .name("viewer".into())
                .spawn(move || run(&prefix, &config, &options, &stop, ready_tx))
                .context("cannot start the viewer thread")?
        };
        match ready_rx.recv() {
            Ok(()) => Ok(Viewer {
                stop,
                thread: Some(thread),
            }),
            // The thread ended before it was ready: its error says why.
            Err(_) => Err(thread
                .join()
                .map_err(|_| anyhow!("the viewer thread panicked"))?
                .err()
                .unwrap_or_else(|| anyhow!("the viewer stopped before it was ready"))),
        }
    }

    /// False once the viewer's thread has ended (Ctrl-C, SIGTERM, or an error).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the viewer, drains what is still queued, closes the recording and writes the GIF.
    pub fn finish(mut self) -> Result<ViewerSummary> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow!("the viewer thread panicked"))?,
            None => Err(anyhow!("the viewer was already finished")),
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn run(
    prefix: &str,
    config: &Config,
    options: &ViewerOptions,
    stop: &AtomicBool,
    ready: mpsc::Sender<()>,
) -> Result<ViewerSummary> {
    // The node first: it installs the SIGINT/SIGTERM handling, and nothing of this process may
    // be visible to a client (the WebSocket, its channels) before a SIGTERM ends it cleanly.
    let bus = Bus::open(prefix, "viewer")?;
    let taps = Taps::open(&bus)?;
    let waitset = bus.waitset()?;
    let _guards = taps.attach(&waitset)?;
    let _tick = waitset.attach_interval(Duration::from_millis(100))?;
    let ctx = foxglove::Context::new();
    let mcap = match &options.record {
        Some(path) => {
            let write_options = foxglove::McapWriteOptions::default()
                .compression(Some(foxglove::McapCompression::Lz4));
            Some(
                ctx.mcap_writer_with_options(write_options)
                    .create_new_buffered_file(path)
                    .with_context(|| format!("--record {}: cannot create it", path.display()))?,
            )
        }
        None => None,
    };
    let live = match options.live_port {
        Some(port) => {
            let server = ctx
                .websocket_server()
                .name("qpick")
                .bind("127.0.0.1", port)
                .start_blocking()
                .with_context(|| {
                    format!("--viewer: cannot serve the Foxglove WebSocket on 127.0.0.1:{port}")
                })?;
            eprintln!(
                "qpick: viewer live on ws://127.0.0.1:{} (Foxglove: Open connection → Foxglove WebSocket)",
                server.port()
            );
            Some(server)
        }
        None => None,
    };
    let mut rec = recorder::Recorder::new(
        &ctx,
        config,
        RecordOptions {
            all_rotations: options.all_rotations,
            image_every: options.image_every.max(1),
            gif: options.gif.is_some(),
        },
    );

    // The caller may go on: every subscription exists.
    let _ = ready.send(());

    // Malformed images are skipped: the processes that use them report them.
    let drain = |rec: &mut recorder::Recorder| -> Result<()> {
        let Taps {
            frames,
            heightmaps,
            proposals,
            transitions,
            states,
            commands,
            sim,
        } = &taps;
        frames.for_each_waiting(|s| {
            if let Ok(v) = FrameView::parse(s.user_header(), s.payload()) {
                rec.on_frame(&v.header, v.color_rgb8, v.depth_m);
            }
        })?;
        heightmaps.for_each_waiting(|s| {
            if let Ok(v) = HeightmapView::parse(s.user_header(), s.payload()) {
                rec.on_heightmap(&v.header, v.cells.color, v.cells.depth);
            }
        })?;
        proposals.for_each_waiting(|s| {
            let h = *s.user_header();
            if let (true, Ok(q)) = (
                s.payload().len() == h.qmaps_len(),
                bytes_as_f32(s.payload()),
            ) {
                rec.on_proposal(&h, q);
            }
        })?;
        transitions.for_each_waiting(|t| rec.on_transition(&t))?;
        states.for_each_waiting(|st| rec.on_robot_state(&st))?;
        commands.for_each_waiting(|c| rec.on_servo_command(&c))?;
        sim.for_each_waiting(|r| rec.on_sim_response(&r))?;
        Ok(())
    };
    while !stop.load(Ordering::Relaxed) && !bus.termination_requested() {
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_millis(100),
            )
            .map_err(|e| anyhow!("viewer wait set: {e:?}"))?;
        drain(&mut rec)?;
    }
    // What arrived between the last wake-up and the stop.
    drain(&mut rec)?;

    let mut summary = ViewerSummary {
        counts: rec.counts.clone(),
        recording: options.record.clone(),
        gif: options.gif.clone(),
        ..Default::default()
    };
    if let (Some(gif), Some(path)) = (rec.gif.as_ref(), options.gif.as_ref()) {
        gif.write(path)?;
        summary.gif_frames = gif.frames();
        summary.gif_grasps_marked = gif.grasps_marked();
        summary.gif_pushes_marked = gif.pushes_marked();
    }
    drop(rec);
    if let Some(m) = mcap {
        m.close()
            .map_err(|e| anyhow!("--record: cannot finish the recording: {e}"))?;
    }
    if let Some(server) = live {
        server.stop().wait_blocking();
    }
    Ok(summary)
}

/// The shipped camera (640 × 480, 0.7 m above the workspace centre, looking down), for tests.
#[cfg(test)]
pub(crate) fn test_camera_header() -> ipc_types::FrameHeader {
    ipc_types::FrameHeader {
        fx: 450.0,
        fy: 450.0,
        cx: 320.0,
        cy: 240.0,
        camera_to_world: ipc_types::look_at([0.5, 0.0, 0.7], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]),
        width: 640,
        height: 480,
        ..Default::default()
    }
}

/// Runs the deployment with the viewer attached when one is asked for; the recording and
/// the GIF are finished (and reported on stderr) before an error of the deployment returns.
pub fn supervise(
    sup: &crate::supervisor::SupervisorOptions,
    options: &ViewerOptions,
) -> Result<Option<ViewerSummary>> {
    if !options.wanted() {
        crate::supervisor::run(sup)?;
        return Ok(None);
    }
    let mut viewer = None;
    let result = crate::supervisor::run_attached(sup, &mut || {
        viewer = Some(Viewer::start(
            &sup.config.deployment.prefix,
            &sup.config,
            options.clone(),
        )?);
        Ok(())
    });
    let summary = viewer.map(Viewer::finish).transpose();
    result?;
    let summary = summary?;
    if let Some(s) = &summary {
        let c = &s.counts;
        if let Some(path) = &s.recording {
            eprintln!(
                "qpick: recorded {} camera frames, {} heightmaps, {} proposals, {} actions and {} transitions to {}",
                c.camera_frames,
                c.heightmaps,
                c.proposals,
                c.actions,
                c.transitions,
                path.display()
            );
        }
    }
    Ok(summary)
}
