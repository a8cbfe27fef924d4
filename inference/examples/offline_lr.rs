//! Offline check of how fast the Q-network learns to tell held grasps from failures, for a few
//! learning rates, on a training session's replay memory (first 75 % train, last 25 % held out).
//! `cargo run --release -p inference --example offline_lr -- runs/default 1e-4,1e-3,3e-3`
use std::path::Path;

use inference::learner::load_heightmap_png;
use inference::optim::SgdParams;
use inference::QModel;
use ipc_types::config::ModelConfig;
use ipc_types::records::session::{read_replay_log, ReplayEntry, HEIGHTMAPS_DIR, REPLAY_LOG};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let session = Path::new(args.get(1).map(String::as_str).unwrap_or("runs/default"));
    let lrs: Vec<f64> = args
        .get(2)
        .map(String::as_str)
        .unwrap_or("1e-4,1e-3")
        .split(',')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    let entries = read_replay_log(&session.join(REPLAY_LOG))?;
    let hms = session.join(HEIGHTMAPS_DIR);
    let usable: Vec<(ReplayEntry, inference::HeightmapData)> = entries
        .into_iter()
        .filter(|e| e.outcome & ipc_types::outcome::INVALID == 0)
        .filter_map(|e| load_heightmap_png(&hms, e.frame_id_s).ok().map(|h| (e, h)))
        .take(1200)
        .collect();
    let split = usable.len() * 3 / 4;
    println!(
        "{} transitions ({} train, {} held out)",
        usable.len(),
        split,
        usable.len() - split
    );
    for lr in lrs {
        let model = QModel::new(&ModelConfig::default(), 224, 224)?;
        let mut opt = model.sgd(SgdParams {
            learning_rate: lr,
            momentum: 0.9,
            weight_decay: 2e-5,
        });
        for (e, h) in &usable[..split] {
            // Reward-only label: does the net learn which grasps hold?
            let _ = model.train_step(
                &mut opt,
                h.view(),
                e.primitive as usize,
                e.rotation as usize,
                e.row as usize,
                e.col as usize,
                e.reward,
            );
        }
        let (mut held, mut failed) = (Vec::new(), Vec::new());
        for (e, h) in &usable[split..] {
            let Ok(q) = model.q_at(
                h.view(),
                e.primitive as usize,
                e.rotation as usize,
                e.row as usize,
                e.col as usize,
                false,
            ) else {
                continue;
            };
            let v = inference::ops::to_vec_f32(&q)?[0];
            if e.outcome & ipc_types::outcome::HELD != 0 {
                held.push(v)
            } else {
                failed.push(v)
            }
        }
        // AUC: probability a held grasp scores above a failed one.
        let mut wins = 0.0;
        for a in &held {
            for b in &failed {
                wins += if a > b {
                    1.0
                } else if a == b {
                    0.5
                } else {
                    0.0
                };
            }
        }
        let auc = wins / (held.len() * failed.len()).max(1) as f64;
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
        println!(
            "lr {lr:e}: held-out AUC {auc:.3}, mean Q held {:.3} failed {:.3}",
            mean(&held),
            mean(&failed)
        );
    }
    Ok(())
}
