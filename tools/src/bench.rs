//! `qpick bench`: the benchmark suite as one command, printing a stable table (or `--json`)
//! of each figure beside its baseline as a ratio. The micro benchmarks also exist as criterion
//! benches in the crates; this command is the whole-system view with the same code paths.

use ipc_types::Receive;
use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::messages::{CameraTrigger, FrameHeader, FrameLayout, HeightmapHeader};
use ipc_types::records::transition::{read_transitions, TRANSITIONS_FILE};
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{self, Bus};
use serde::Serialize;

/// One row of the benchmark table.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct BenchRow {
    pub name: String,
    pub median: f64,
    pub p90: f64,
    pub unit: String,
    /// The row (or external peer) this one is compared with.
    pub baseline: Option<String>,
    /// `median / baseline median` (below 1: faster than the baseline).
    pub ratio: Option<f64>,
}

/// Summary statistics of repeated samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    pub median: f64,
    pub p90: f64,
}

impl Stats {
    pub fn of(samples: &mut [f64]) -> Stats {
        assert!(!samples.is_empty(), "no samples");
        samples.sort_by(|a, b| a.total_cmp(b));
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Stats {
            median: at(0.5),
            p90: at(0.9),
        }
    }
}

/// Times `f` `n` times after `warmup` runs; samples in microseconds.
pub fn time_us(warmup: usize, n: usize, mut f: impl FnMut() -> Result<()>) -> Result<Stats> {
    for _ in 0..warmup {
        f()?;
    }
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        f()?;
        samples.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok(Stats::of(&mut samples))
}

pub fn row(name: &str, stats: Stats, unit: &str, baseline: Option<(&str, Stats)>) -> BenchRow {
    BenchRow {
        name: name.into(),
        median: stats.median,
        p90: stats.p90,
        unit: unit.into(),
        baseline: baseline.map(|(n, _)| n.to_string()),
        ratio: baseline.map(|(_, b)| stats.median / b.median),
    }
}

/// Prints rows as the stable table format (also used in BENCHMARKS.md).
pub fn format_table(rows: &[BenchRow]) -> String {
    let mut out = format!(
        "| {:<34} | {:>12} | {:>12} | {:<6} | {:<26} | {:>8} |\n|{}|{}|{}|{}|{}|{}|\n",
        "name",
        "median",
        "p90",
        "unit",
        "baseline",
        "ratio",
        "-".repeat(36),
        "-".repeat(14),
        "-".repeat(14),
        "-".repeat(8),
        "-".repeat(28),
        "-".repeat(10)
    );
    for r in rows {
        out.push_str(&format!(
            "| {:<34} | {:>12.3} | {:>12.3} | {:<6} | {:<26} | {:>8} |\n",
            r.name,
            r.median,
            r.p90,
            r.unit,
            r.baseline.as_deref().unwrap_or("-"),
            r.ratio.map_or("-".to_string(), |x| format!("{x:.3}"))
        ));
    }
    out
}

const FRAME_W: usize = 640;
const FRAME_H: usize = 480;

/// IPC latency of a 640×480 RGB-D frame (2.15 MB) to another process, beside a memcpy of the
/// same bytes and a Unix-socket transfer of them.
pub fn ipc_rows(samples: usize) -> Result<Vec<BenchRow>> {
    let layout = FrameLayout::new(FRAME_W, FRAME_H);
    let bytes = layout.total_len;
    let src = vec![7u8; bytes];
    let mut dst = vec![0u8; bytes];
    let memcpy = time_us(20, samples, || {
        dst.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&dst);
        Ok(())
    })?;

    let unix = unix_socket_us(&src, samples)?;
    let ipc = iceoryx_frame_us(layout, samples)?;
    let mb = bytes as f64 / 1e6;
    Ok(vec![
        row(
            &format!("ipc_frame_{mb:.2}MB_send_to_receive"),
            ipc,
            "us",
            Some(("unix_socket_same_bytes", unix)),
        ),
        row(
            &format!("ipc_frame_{mb:.2}MB_vs_memcpy"),
            ipc,
            "us",
            Some(("memcpy_same_bytes", memcpy)),
        ),
        row(
            "unix_socket_same_bytes",
            unix,
            "us",
            Some(("memcpy_same_bytes", memcpy)),
        ),
        row("memcpy_same_bytes", memcpy, "us", None),
    ])
}

fn unix_socket_us(src: &[u8], samples: usize) -> Result<Stats> {
    let (mut a, mut b) = UnixStream::pair()?;
    let len = src.len();
    let reader = std::thread::spawn(move || -> std::io::Result<()> {
        let mut buf = vec![0u8; len];
        loop {
            match b.read_exact(&mut buf) {
                Ok(()) => b.write_all(&[1])?,
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    });
    let mut ack = [0u8; 1];
    let stats = time_us(5, samples, || {
        a.write_all(src)?;
        a.read_exact(&mut ack)?;
        Ok(())
    })?;
    drop(a);
    reader
        .join()
        .map_err(|_| anyhow::anyhow!("unix socket reader panicked"))??;
    Ok(stats)
}

/// One-way latency measured by the receiving process: its receive stamp minus the sender's
/// stamp taken right before `send()` (one monotonic clock on one host).
fn iceoryx_frame_us(layout: FrameLayout, samples: usize) -> Result<Stats> {
    let prefix = format!("qpickbench{}", std::process::id());
    let exe = std::env::current_exe()?;
    let bus = Bus::open(&prefix, "bench-sender")?;
    let frames = bus.slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, layout.total_len)?;
    let replies = bus.inbox::<CameraTrigger>(&services::CAMERA_TRIGGER)?;
    let mut child = Command::new(exe)
        .args(["__bench-echo", "--prefix", &prefix])
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the IPC echo process")?;
    let fill = vec![3u8; layout.total_len];
    let result = (|| -> Result<Stats> {
        // Wait until the echo process subscribed.
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut id = 0u64;
        loop {
            id += 1;
            send_frame(&frames, &fill, id)?;
            if replies
                .receive_timeout(Duration::from_millis(100))?
                .is_some()
            {
                break;
            }
            if Instant::now() > deadline {
                bail!("IPC echo process did not answer within 10 s");
            }
        }
        while replies
            .receive_timeout(Duration::from_millis(50))?
            .is_some()
        {}
        let mut lat = Vec::with_capacity(samples);
        for _ in 0..samples + 5 {
            id += 1;
            send_frame(&frames, &fill, id)?;
            let reply = replies
                .receive_timeout(Duration::from_secs(2))?
                .context("IPC echo process stopped answering")?;
            lat.push(reply.stamp_ns as f64 / 1e3);
        }
        Ok(Stats::of(&mut lat[5..]))
    })();
    let _ = child.kill();
    let _ = child.wait();
    drop(frames);
    drop(replies);
    drop(bus);
    result
}

fn send_frame(frames: &transport::SliceOutbox<FrameHeader>, fill: &[u8], id: u64) -> Result<()> {
    let header = FrameHeader {
        frame_id: id,
        ..Default::default()
    };
    frames.send_with::<transport::TransportError>(header, fill.len(), |h, out| {
        out.put(fill)?;
        h.stamps.frame_published_ns = monotonic_ns();
        Ok(())
    })?;
    Ok(())
}

/// The hidden echo process of the IPC benchmark: answers each frame with its one-way latency.
pub fn bench_echo(prefix: &str) -> Result<()> {
    let bus = Bus::open(prefix, "bench-echo")?;
    let frames = bus.slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)?;
    let replies = bus.outbox::<CameraTrigger>(&services::CAMERA_TRIGGER)?;
    let waitset = bus.waitset()?;
    let guard = waitset.attach_notification(frames.listener())?;
    waitset.wait_and_process(|id| {
        if id.has_event_from(&guard) {
            frames.drain_events();
            while let Ok(Some(sample)) = frames.receive() {
                let latency =
                    monotonic_ns().saturating_sub(sample.user_header().stamps.frame_published_ns);
                // Touch the payload like a consumer would read its first row.
                std::hint::black_box(sample.payload().first());
                let _ = replies.send(CameraTrigger {
                    trigger_id: sample.user_header().frame_id,
                    stamp_ns: latency,
                });
            }
        }
        iceoryx2::prelude::CallbackProgression::Continue
    })?;
    Ok(())
}

/// A fixed target from an issue, as a baseline.
fn target(name: &str, median: f64) -> (&str, Stats) {
    (
        name,
        Stats {
            median,
            p90: median,
        },
    )
}

/// Render, physics step and reset of a 30-object scene, in-process.
pub fn sim_rows(samples: usize) -> Result<Vec<BenchRow>> {
    use sim_server::camera::Camera;
    use sim_server::world::SimWorld;
    let config = ipc_types::Config::default();
    let mut world = SimWorld::new(&config).map_err(|e| anyhow::anyhow!("{e}"))?;
    let reset = time_us(1, samples.clamp(3, 10), || {
        world.reset_random(1234, 30);
        Ok(())
    })?;
    let mut camera = Camera::new(&config.camera);
    let render = time_us(3, samples, || {
        std::hint::black_box(camera.render(&world));
        Ok(())
    })?;
    // A tick with the arm moving a little, so the arm bodies and contacts are updated.
    let home = config.robot.home_joint_positions_rad;
    let mut k = 0usize;
    let tick = time_us(10, samples * 10, || {
        k += 1;
        let mut q = home;
        q[0] += 0.001 * (k % 100) as f64;
        std::hint::black_box(world.step_tick(q));
        Ok(())
    })?;
    let period_us = config.clock.servo_period_s() * 1e6;
    Ok(vec![
        row(
            "render_640x480_30_objects",
            render,
            "us",
            Some(target("target_10ms", 10_000.0)),
        ),
        row(
            "physics_tick_125hz_30_objects",
            tick,
            "us",
            Some(target("real_time_tick_8ms", period_us)),
        ),
        row(
            "reset_drop_30_objects",
            reset,
            "us",
            Some(target("target_1s", 1_000_000.0)),
        ),
    ])
}

/// IK and ruckig planning.
pub fn controller_rows(samples: usize) -> Result<Vec<BenchRow>> {
    use controller::kinematics::GraspPose;
    use controller::primitives::planner_from_config;
    use controller::trajectory::JointSample;
    let config = ipc_types::Config::default();
    let mut planner = planner_from_config(&config);
    let home = JointSample::at_rest(config.robot.home_joint_positions_rad);
    let pose = GraspPose::new(0.55, 0.1, 0.2, 0.8).isometry();
    let n = samples * 100;
    let ik = time_us(100, n, || {
        std::hint::black_box(
            planner
                .kin
                .ik_nearest(std::hint::black_box(&pose), &home.q)
                .ok(),
        );
        Ok(())
    })?;
    let above = planner
        .kin
        .ik_nearest(&pose, &home.q)
        .map_err(|e| anyhow::anyhow!("bench pose: {e}"))?;
    let plan = time_us(100, n, || {
        std::hint::black_box(planner.plan_joint(&home, std::hint::black_box(&above)).ok());
        Ok(())
    })?;
    Ok(vec![
        row(
            "ik_nearest_ur5",
            ik,
            "us",
            Some(target("target_10us", 10.0)),
        ),
        row(
            "ruckig_plan_6dof_segment",
            plan,
            "us",
            Some(target("target_20us", 20.0)),
        ),
    ])
}

/// A frame of `objects` dropped blocks rendered by the simulator's camera, as it travels.
fn rendered_frame(
    config: &ipc_types::Config,
    seed: u64,
    objects: usize,
) -> Result<(FrameHeader, Vec<u8>)> {
    use sim_server::camera::Camera;
    use sim_server::world::SimWorld;
    let mut world = SimWorld::new(config).map_err(|e| anyhow::anyhow!("{e}"))?;
    world.reset_random(seed, objects);
    let mut camera = Camera::new(&config.camera);
    let header = camera.next_header(1, 1, 0);
    let (rgb, depth) = camera.render(&world);
    let layout = FrameLayout::new(header.width as usize, header.height as usize);
    let mut payload = vec![0u8; layout.total_len];
    payload[..rgb.len()].copy_from_slice(rgb);
    payload[layout.depth_offset..].copy_from_slice(transport::f32_as_bytes(depth));
    Ok((header, payload))
}

/// Heightmap projection of a rendered frame, beside the naive per-point version.
pub fn perception_rows(samples: usize) -> Result<Vec<BenchRow>> {
    let config = ipc_types::Config::default();
    let (header, payload) = rendered_frame(&config, 77, 20)?;
    let ws = config.workspace.bounds;
    let cell = config.workspace.cell_m;
    let mut projector = perception::Projector::new();
    let mut out = perception::Heightmap::zeros(0, 0);
    let fast = time_us(5, samples, || {
        projector.project_into(&header, &payload, &ws, cell, &mut out)?;
        Ok(())
    })?;
    let naive = time_us(2, samples.min(30), || {
        std::hint::black_box(perception::project_naive(&header, &payload, &ws, cell)?);
        Ok(())
    })?;
    Ok(vec![
        row(
            "heightmap_projection_640x480",
            fast,
            "us",
            Some(("naive_per_point_projection", naive)),
        ),
        row(
            "heightmap_projection_vs_target",
            fast,
            "us",
            Some(target("target_3ms", 3_000.0)),
        ),
        row("naive_per_point_projection", naive, "us", None),
    ])
}

/// The frame path through shared memory, in-process: the simulator renders straight into the
/// loaned frame, beside the way it did before (render into its own buffers, then copy into
/// the loan); both sent and received, interleaved.
pub fn frame_publish_rows(samples: usize) -> Result<Vec<BenchRow>> {
    use sim_server::camera::Camera;
    use sim_server::world::SimWorld;
    let config = ipc_types::Config::default();
    let mut world = SimWorld::new(&config).map_err(|e| anyhow::anyhow!("{e}"))?;
    world.reset_random(1234, 30);
    let camera = std::cell::RefCell::new(Camera::new(&config.camera));
    let layout = camera.borrow().layout();
    let bus = Bus::open(&format!("qpickbenchfp{}", std::process::id()), "bench")?;
    let frames = bus.slice_outbox(&services::CAMERA_FRAME, layout.total_len)?;
    let inbox = bus.slice_inbox(&services::CAMERA_FRAME)?;
    let received = |inbox: &transport::SliceInbox<FrameHeader>| -> Result<()> {
        let s = inbox.receive()?.context("frame not received")?;
        std::hint::black_box(s.payload().len());
        Ok(())
    };
    let id = std::cell::Cell::new(0u64);
    let next_id = || {
        id.set(id.get() + 1);
        id.get()
    };
    let (into_loan, copied) = time_pair_us(
        samples,
        || {
            camera.borrow_mut().publish(&frames, &world, next_id())?;
            received(&inbox)
        },
        || {
            let mut camera = camera.borrow_mut();
            let header = camera.next_header(next_id(), monotonic_ns(), 0);
            let (rgb, depth) = camera.render(&world);
            frames.send_with::<transport::TransportError>(header, layout.total_len, |_, w| {
                w.put(rgb)?;
                w.align(4)?;
                w.put_f32s(depth)
            })?;
            received(&inbox)
        },
    )?;
    Ok(vec![row(
        "frame_render_into_loan_send_receive",
        into_loan,
        "us",
        Some(("frame_render_then_copy_send_receive", copied)),
    )])
}

/// The heightmap path through shared memory, in-process: perception scans the frame and writes
/// the cells straight into the loaned heightmap, beside the way it did before (project into
/// its own heightmap, then copy into the loan); both sent and received, interleaved.
pub fn heightmap_publish_rows(samples: usize) -> Result<Vec<BenchRow>> {
    let config = ipc_types::Config::default();
    let (frame, payload) = rendered_frame(&config, 77, 20)?;
    let node = std::cell::RefCell::new(perception::PerceptionNode::from_config(&config));
    let mut projector = perception::Projector::new();
    let mut own = perception::Heightmap::zeros(0, 0);
    let (ws, cell) = (config.workspace.bounds, config.workspace.cell_m);
    let len = node.borrow().layout().total_len;
    let header = node.borrow_mut().scan(&frame, &payload)?;
    let bus = Bus::open(&format!("qpickbenchhp{}", std::process::id()), "bench")?;
    let heightmaps = bus.slice_outbox(&services::HEIGHTMAP, len)?;
    let inbox = bus.slice_inbox(&services::HEIGHTMAP)?;
    let received = |inbox: &transport::SliceInbox<HeightmapHeader>| -> Result<()> {
        let s = inbox.receive()?.context("heightmap not received")?;
        std::hint::black_box(s.payload().len());
        Ok(())
    };
    let (into_loan, copied) = time_pair_us(
        samples,
        || {
            let mut node = node.borrow_mut();
            let header = node.scan(&frame, &payload)?;
            heightmaps.send_with::<transport::TransportError>(header, len, |h, w| {
                node.write(&frame, &payload, h, w)
            })?;
            received(&inbox)
        },
        || {
            // The header as perception filled it before (no second projection).
            projector.project_into(&frame, &payload, &ws, cell, &mut own)?;
            heightmaps.send_with::<transport::TransportError>(header, len, |_, w| {
                w.put(&own.color)?;
                w.align(4)?;
                w.put_f32s(&own.depth)
            })?;
            received(&inbox)
        },
    )?;
    Ok(vec![row(
        "heightmap_scan_into_loan_send_receive",
        into_loan,
        "us",
        Some(("heightmap_project_then_copy_send_receive", copied)),
    )])
}

/// Times `f` and `g` alternately (`n` each after one warm-up of each), so both see the same
/// machine load; samples in microseconds.
pub fn time_pair_us(
    n: usize,
    mut f: impl FnMut() -> Result<()>,
    mut g: impl FnMut() -> Result<()>,
) -> Result<(Stats, Stats)> {
    f()?;
    g()?;
    let (mut a, mut b) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for _ in 0..n {
        let t = Instant::now();
        f()?;
        a.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        g()?;
        b.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok((Stats::of(&mut a), Stats::of(&mut b)))
}

/// The project's convolution op ([`inference::conv`]) against candle's `conv2d` on the light
/// trunk's two 3×3 shapes (16 padded rotations), forward and forward + backward, interleaved.
pub fn conv_rows(samples: usize) -> Result<Vec<BenchRow>> {
    use candle_core::{Device, Tensor, Var};
    use candle_nn::{Conv2d, Conv2dConfig};
    let dev = Device::Cpu;
    let mut rows = Vec::new();
    // (name, batch, c_in, c_out, side, stride): a residual block's conv and the strided `down`.
    for (name, b, c, o, side, stride) in [
        ("block_b16_32x40x40", 16, 32, 32, 40, 1),
        ("down_b16_16x80x80_s2", 16, 16, 32, 80, 2),
    ] {
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (b, c, side, side), &dev)?)?;
        let w = Tensor::randn(0f32, 0.1, (o, c, 3, 3), &dev)?;
        let cfg = Conv2dConfig {
            padding: 1,
            stride,
            ..Default::default()
        };
        let layer = Conv2d::new(w, None, cfg);
        let ours = || -> Result<Tensor> { Ok(inference::conv::conv2d(x.as_tensor(), &layer)?) };
        let theirs =
            || -> Result<Tensor> { Ok(candle_core::Module::forward(&layer, x.as_tensor())?) };
        let (a, b) = time_pair_us(
            samples,
            || {
                std::hint::black_box(ours()?);
                Ok(())
            },
            || {
                std::hint::black_box(theirs()?);
                Ok(())
            },
        )?;
        let backward = |y: Tensor| -> Result<()> {
            std::hint::black_box(y.sum_all()?.backward()?);
            Ok(())
        };
        let (c_, d) = time_pair_us(samples, || backward(ours()?), || backward(theirs()?))?;
        let ms = |s: Stats| Stats {
            median: s.median / 1e3,
            p90: s.p90 / 1e3,
        };
        rows.push(row(
            &format!("conv3x3_{name}_forward"),
            ms(a),
            "ms",
            Some(("candle_conv2d", ms(b))),
        ));
        rows.push(row(
            &format!("conv3x3_{name}_forward_backward"),
            ms(c_),
            "ms",
            Some(("candle_conv2d", ms(d))),
        ));
    }
    Ok(rows)
}

/// All-rotation forward and one training step of a backbone on a rendered scene's heightmap.
/// Unpadded rotated views keep the rows' historic names (the network as first benchmarked);
/// padded views (every pixel seen by every rotation, the shipped default) add `_padded`.
pub fn fcn_rows(
    backbone: ipc_types::config::Backbone,
    pad_rotations: bool,
    samples: usize,
) -> Result<Vec<BenchRow>> {
    let mut config = ipc_types::Config::default();
    config.model.backbone = backbone;
    config.model.pad_rotations = pad_rotations;
    let (header, payload) = rendered_frame(&config, 78, 10)?;
    let hm = perception::project(
        &header,
        &payload,
        &config.workspace.bounds,
        config.workspace.cell_m,
    )?;
    let (rows, cols) = (hm.rows, hm.cols);
    let data = inference::model::HeightmapData {
        rows,
        cols,
        color: hm.color.clone(),
        depth: hm.depth.clone(),
    };
    let model = inference::QModel::new(&config.model, rows, cols)?;
    let l = &config.learning;
    let mut opt = model.sgd(inference::optim::SgdParams {
        learning_rate: l.learning_rate,
        momentum: l.momentum,
        weight_decay: l.weight_decay,
    });
    let name = match (backbone, pad_rotations) {
        (ipc_types::config::Backbone::Light, false) => "light",
        (ipc_types::config::Backbone::Light, true) => "light_padded",
        (ipc_types::config::Backbone::Unet, false) => "unet",
        (ipc_types::config::Backbone::Unet, true) => "unet_padded",
        (ipc_types::config::Backbone::Refine, false) => "refine",
        (ipc_types::config::Backbone::Refine, true) => "refine_padded",
        (ipc_types::config::Backbone::RefineBounded, false) => "refine_bounded",
        (ipc_types::config::Backbone::RefineBounded, true) => "refine_bounded_padded",
        (ipc_types::config::Backbone::Densenet121, false) => "densenet121",
        (ipc_types::config::Backbone::Densenet121, true) => "densenet121_padded",
    };
    let r = config.model.num_rotations;
    let forward = time_us(1, samples, || {
        std::hint::black_box(model.infer(data.view())?);
        Ok(())
    })?;
    // The network alone on a prepared batch of rotated views: what the PyTorch peer times.
    let pixels = model.normalised_pixels(data.view());
    let indices: Vec<usize> = (0..r as usize).collect();
    let batch = model.rotated_batch(&pixels, &indices)?;
    let network = time_us(1, samples, || {
        std::hint::black_box(model.forward(&batch, false)?);
        Ok(())
    })?;
    let step = time_us(1, samples, || {
        std::hint::black_box(model.train_step(
            &mut opt,
            data.view(),
            0,
            3,
            rows / 2,
            cols / 2,
            1.0,
        )?);
        Ok(())
    })?;
    let ms = |s: Stats| Stats {
        median: s.median / 1e3,
        p90: s.p90 / 1e3,
    };
    Ok(vec![
        row(
            &format!("fcn_{name}_forward_{r}_rotations"),
            ms(forward),
            "ms",
            Some(target("target_150ms", 150.0)),
        ),
        row(
            &format!("fcn_{name}_network_forward_{r}_views"),
            ms(network),
            "ms",
            Some(target("target_150ms", 150.0)),
        ),
        row(
            &format!("fcn_{name}_training_step"),
            ms(step),
            "ms",
            Some(target("target_150ms", 150.0)),
        ),
    ])
}

/// Gaps between consecutive transitions (s) and each iteration's simulated robot time (s) of
/// one short real `qpick train` run with `extra` arguments.
fn train_run(iterations: u64, tag: &str, extra: &[&str]) -> Result<(Vec<f64>, Vec<f64>)> {
    let dir = std::env::temp_dir().join(format!("qpick-bench-train-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let session = dir.join("session");
    let exe = std::env::current_exe()?;
    let status = Command::new(&exe)
        .args(["train", "--quiet", "--iterations", &iterations.to_string()])
        .arg("--session")
        .arg(&session)
        .args(
            extra
                .iter()
                .map(|a| a.replace("{dir}", &dir.display().to_string())),
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .context("cannot run qpick train for the iteration benchmark")?;
    if !status.success() {
        bail!(
            "qpick train for the iteration benchmark failed ({status}); logs in {}",
            session.join("logs").display()
        );
    }
    let records = read_transitions(&session.join(TRANSITIONS_FILE))?;
    let gaps: Vec<f64> = records
        .windows(2)
        .map(|w| (w[1].stamp_ns.saturating_sub(w[0].stamp_ns)) as f64 / 1e9)
        .collect();
    if gaps.is_empty() {
        bail!("the iteration benchmark produced fewer than two transitions");
    }
    let motion: Vec<f64> = records.iter().map(|r| r.motion_time_s).collect();
    let _ = std::fs::remove_dir_all(&dir);
    Ok((gaps, motion))
}

/// Median gap between consecutive transitions of short real `qpick train` runs (seconds),
/// beside the paper's ≈ 30 s per iteration on a CPU; and the same with the viewer recording
/// everything to MCAP, beside the viewer off (runs alternate, two of each, same seeds).
pub fn training_iteration_rows(iterations: u64) -> Result<Vec<BenchRow>> {
    let (mut off, mut on, mut motion) = (Vec::new(), Vec::new(), Vec::new());
    for round in 0..2 {
        let (gaps, m) = train_run(iterations, &format!("off{round}"), &[])?;
        off.extend(gaps);
        motion.extend(m);
        let (gaps, _) = train_run(
            iterations,
            &format!("rec{round}"),
            &["--record", "{dir}/run.mcap"],
        )?;
        on.extend(gaps);
    }
    let wall = Stats::of(&mut off);
    let viewer = Stats::of(&mut on);
    Ok(vec![
        row(
            "training_iteration_wall_125hz_lockstep",
            wall,
            "s",
            Some(target("paper_cpu_30s", 30.0)),
        ),
        row(
            "training_iteration_simulated_robot_time",
            Stats::of(&mut motion),
            "s",
            Some(target("target_cycle_6s", 6.0)),
        ),
        row(
            "training_iteration_wall_viewer_recording",
            viewer,
            "s",
            Some(("training_iteration_wall_125hz_lockstep", wall)),
        ),
    ])
}

/// A group of bench rows (`qpick bench --only GROUP`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Group {
    Ipc,
    Sim,
    Controller,
    Perception,
    Fcn,
    Training,
}

/// Rows for the suite (every group when `only` is empty); `full` adds the densenet121
/// backbone (minutes on this CPU).
pub fn run_suite(quick: bool, full: bool, only: &[Group]) -> Result<Vec<BenchRow>> {
    let n = if quick { 20 } else { 200 };
    let wanted = |g: Group| only.is_empty() || only.contains(&g);
    let fcn_samples = if quick { 3 } else { 20 };
    let mut rows = Vec::new();
    if wanted(Group::Ipc) {
        rows.extend(ipc_rows(n)?);
    }
    if wanted(Group::Sim) {
        rows.extend(sim_rows(n)?);
        rows.extend(frame_publish_rows(n)?);
    }
    if wanted(Group::Controller) {
        rows.extend(controller_rows(n)?);
    }
    if wanted(Group::Perception) {
        rows.extend(perception_rows(n)?);
        rows.extend(heightmap_publish_rows(n)?);
    }
    if wanted(Group::Fcn) {
        use ipc_types::config::Backbone;
        rows.extend(conv_rows(if quick { 5 } else { 30 })?);
        for (backbone, pad) in [
            (Backbone::Light, false),
            (Backbone::Light, true),
            (Backbone::Unet, true),
            (Backbone::Refine, true),
        ] {
            rows.extend(fcn_rows(backbone, pad, fcn_samples)?);
        }
        if full {
            rows.extend(fcn_rows(Backbone::Densenet121, false, 2)?);
        }
    }
    if wanted(Group::Training) {
        rows.extend(training_iteration_rows(if quick { 10 } else { 40 })?);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_pick_median_and_p90() {
        let mut v: Vec<f64> = (1..=10).map(f64::from).rev().collect();
        let s = Stats::of(&mut v);
        assert_eq!(s.median, 6.0);
        assert_eq!(s.p90, 9.0);
    }

    #[test]
    fn table_has_stable_columns_and_ratio() {
        let a = Stats {
            median: 2.0,
            p90: 3.0,
        };
        let b = Stats {
            median: 4.0,
            p90: 5.0,
        };
        let rows = vec![row("x", a, "us", Some(("y", b))), row("y", b, "us", None)];
        let t = format_table(&rows);
        assert!(t.starts_with("| name"));
        assert!(t.contains("0.500"), "{t}");
        assert_eq!(t.lines().count(), 4);
    }
}
