use inference::learner::{
    load_heightmap_png, power_law_rank, quantise_depth, save_heightmap_png, target_value, Learner,
    ReplayMemory,
};
use inference::model::SplitMix64;
use inference::{HeightmapData, QModel};
use ipc_types::config::{LearningConfig, ModelConfig};
use ipc_types::messages::{outcome, Action, Transition};
use ipc_types::records::session::ReplayEntry;

fn entry(iteration: u64, reward: f32, surprise: f32) -> ReplayEntry {
    ReplayEntry {
        iteration,
        frame_id_s: iteration + 1000,
        frame_id_s_next: iteration + 1001,
        rotation: 0,
        row: 0,
        col: 0,
        reward,
        next_max_q: 0.0,
        predicted_q: 0.0,
        label: reward,
        outcome: 0,
        epsilon: 0.0,
        surprise,
        primitive: 0,
    }
}

fn action(rotation_index: u32, row: u32, col: u32) -> Action {
    Action {
        rotation_index,
        row,
        col,
        primitive: 0,
    }
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("qpick-learner-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn power_law_rank_covers_the_range_and_prefers_the_top() {
    assert_eq!(power_law_rank(1, 0.7, 2.0), 0);
    assert_eq!(power_law_rank(10, 0.0, 2.0), 0);
    assert_eq!(power_law_rank(10, 1.0, 2.0), 9);
    // Density a·x^(a−1) with a = 2: P(x > ½) = 3/4.
    let mut rng = SplitMix64(1);
    let n = 20_000;
    let top_half = (0..n)
        .filter(|_| power_law_rank(101, rng.next_f64(), 2.0) > 50)
        .count();
    let frac = top_half as f64 / n as f64;
    assert!((frac - 0.75).abs() < 0.02, "{frac}");
}

#[test]
fn replay_returns_the_ranked_entry_itself_not_its_neighbour() {
    // Iterations start at 7 and the memory is not in surprise order: an index into a
    // sub-slice or an iteration/position mix-up (VPG's off-by-one) picks the wrong one.
    let mut m = ReplayMemory::default();
    let surprises = [0.3f32, 0.9, 0.1, 0.5, 0.7];
    for (k, s) in surprises.iter().enumerate() {
        m.push(entry(7 + k as u64, 0.0, *s));
    }
    let ranked: Vec<u64> = m
        .ranked_candidates(None, None)
        .iter()
        .map(|&i| m.entries[i].iteration)
        .collect();
    assert_eq!(ranked, vec![9, 7, 10, 11, 8], "ascending surprise");
    // Rank k of 5 is drawn when round(4·x) = k with x = u^(1/2): P = F((k+½)/4) − F((k−½)/4),
    // F(x) = x², so each iteration must come up with its own rank's probability.
    let n = 20_000;
    let mut hits = std::collections::HashMap::new();
    let mut rng = SplitMix64(3);
    for _ in 0..n {
        *hits
            .entry(m.sample(&mut rng, 2.0, None, None).unwrap())
            .or_insert(0usize) += 1;
    }
    let f = |x: f64| x.clamp(0.0, 1.0).powi(2);
    for (rank, it) in ranked.iter().enumerate() {
        let want = f((rank as f64 + 0.5) / 4.0) - f((rank as f64 - 0.5) / 4.0);
        let got = hits.get(it).copied().unwrap_or(0) as f64 / n as f64;
        assert!(
            (got - want).abs() < 0.015,
            "iteration {it} (rank {rank}): {got} vs {want}; {hits:?}"
        );
    }
    assert_eq!(hits.len(), 5);
    // Excluding the newest iteration and preferring the other reward class, as VPG.
    m.push(entry(12, 1.0, 0.0));
    let mut rng = SplitMix64(4);
    for _ in 0..100 {
        let s = m.sample(&mut rng, 2.0, Some(8), Some(0.0)).unwrap();
        assert_eq!(s, 12, "only iteration 12 has a reward other than 0");
        let s = m.sample(&mut rng, 2.0, Some(12), Some(1.0)).unwrap();
        assert_ne!(s, 12);
    }
}

#[test]
fn target_counts_the_future_only_when_the_scene_changed() {
    assert_eq!(target_value(1.0, 0.8, true, 0.5), 1.4);
    assert_eq!(target_value(0.5, 0.8, true, 0.5), 0.9);
    // A grasp that touched an object, held nothing and changed nothing: s′ ≈ s, so no
    // bootstrap (before the fix this was 0.9 and climbed toward 1 with Q(s)).
    assert_eq!(target_value(0.5, 0.8, false, 0.5), 0.5);
    assert_eq!(target_value(0.0, 0.8, false, 0.5), 0.0);
    // A push-like miss that moved something without contact still sees the future.
    assert_eq!(target_value(0.0, 0.8, true, 0.5), 0.4);
    assert_eq!(target_value(1.0, f32::NAN, true, 0.5), 1.0);
}

#[test]
fn a_received_transition_bootstraps_only_on_its_scene_changed_flag() {
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let mut l = Learner::open(&LearningConfig::default(), &model, serde_json::Value::Null).unwrap();
    let touched = transition(0, 100, 0.5); // CONTACT, no SCENE_CHANGED
    let mut moved = transition(1, 101, 0.5);
    moved.outcome |= outcome::SCENE_CHANGED;
    l.receive(&touched).unwrap();
    l.receive(&moved).unwrap();
    assert_eq!(l.memory.entries[0].label, 0.5);
    assert_eq!(l.memory.entries[1].label, 0.5 + 0.5 * 0.4);
}

#[test]
fn replayed_targets_are_recomputed_with_the_current_network() {
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let cfg = LearningConfig {
        replay_updates_per_iteration: 1,
        refresh_replay_targets: true,
        ..Default::default()
    };
    let mut l = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
    for f in 0..3 {
        l.observe_heightmap(100 + f, heightmap(f)).unwrap();
    }
    // Iteration 0 placed an object (changed the scene) and arrived with a stale max Q(s′).
    let mut placed = transition(0, 100, 1.0);
    placed.outcome |= outcome::SCENE_CHANGED | outcome::PLACED;
    placed.next_max_q = 7.0;
    l.receive(&placed).unwrap();
    assert_eq!(l.memory.entries[0].label, 1.0 + 0.5 * 7.0);
    l.train_next(&model).unwrap();
    // What the current network says max Q(s′) is (BatchNorm statistics move with every
    // training step, so this is read right before the replay that uses it).
    let now = model.infer(heightmap(1).view()).unwrap();
    let max_q = now.best().map_or(f32::NEG_INFINITY, |b| b.q);
    // Iteration 1 cannot be trained (its action is out of range: nothing moves), then it
    // replays iteration 0, the only other entry.
    let mut wild = transition(1, 101, 0.0);
    wild.action.rotation_index = 99;
    l.receive(&wild).unwrap();
    l.train_next(&model).unwrap();
    let label = l.memory.entries[0].label;
    assert!(
        (label - (1.0 + 0.5 * max_q)).abs() < 1e-4,
        "label {label} vs 1 + 0.5 · {max_q} from the network (stale: 4.5)"
    );
    // With the knob off the label stays frozen.
    let mut frozen = Learner::open(
        &LearningConfig {
            refresh_replay_targets: false,
            ..cfg
        },
        &model,
        serde_json::Value::Null,
    )
    .unwrap();
    for f in 0..3 {
        frozen.observe_heightmap(100 + f, heightmap(f)).unwrap();
    }
    frozen.receive(&placed).unwrap();
    frozen.train_next(&model).unwrap();
    frozen.receive(&transition(1, 101, 0.0)).unwrap();
    frozen.train_next(&model).unwrap();
    assert_eq!(frozen.memory.entries[0].label, 4.5);
}

#[test]
fn heightmap_png_round_trip_keeps_quantised_depth_exactly() {
    let dir = temp_dir("png");
    let mut hm = HeightmapData {
        rows: 5,
        cols: 7,
        color: (0..105).map(|v| v as u8).collect(),
        depth: vec![0.0; 35],
    };
    for (k, d) in hm.depth.iter_mut().enumerate() {
        *d = k as f32 * 0.0123456;
    }
    quantise_depth(&mut hm);
    save_heightmap_png(&dir, 42, &hm).unwrap();
    let back = load_heightmap_png(&dir, 42).unwrap();
    assert_eq!(back.color, hm.color);
    for (a, b) in back.depth.iter().zip(&hm.depth) {
        assert!((a - b).abs() < 1e-7, "{a} vs {b}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn transition(iteration: u64, frame: u64, reward: f32) -> Transition {
    Transition {
        iteration,
        frame_id_s: frame,
        frame_id_s_next: frame + 1,
        action: action(2, 20, 18),
        reward,
        predicted_q: 0.1,
        next_max_q: 0.4,
        epsilon: 0.5,
        outcome: if reward > 0.0 { outcome::CONTACT } else { 0 },
        ..Default::default()
    }
}

fn heightmap(k: u64) -> HeightmapData {
    let mut hm = HeightmapData::uniform(40, 40, 60, 0.0);
    let cols = hm.cols;
    for r in 15..25 {
        for c in (10 + k as usize % 5)..(22 + k as usize % 5) {
            hm.depth[r * cols + c] = 0.03;
        }
    }
    hm
}

#[test]
fn session_persists_acks_watermark_ignores_duplicates_and_resumes() {
    let dir = temp_dir("session");
    let cfg = LearningConfig {
        session_dir: dir.display().to_string(),
        checkpoint_every: 2,
        ..Default::default()
    };
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let mut l = Learner::open(&cfg, &model, serde_json::json!({"test": true})).unwrap();
    for f in 0..4 {
        l.observe_heightmap(100 + f, heightmap(f)).unwrap();
    }
    assert!(dir.join("heightmaps/0000000100.depth.png").exists());
    for it in [0u64, 1] {
        l.receive(&transition(it, 100 + it, 0.5)).unwrap();
    }
    assert_eq!(l.ack().persisted_through, 2);
    // A gap: 3 arrives before 2; the watermark waits for 2.
    l.receive(&transition(3, 103, 0.0)).unwrap();
    assert_eq!(l.ack().persisted_through, 2);
    assert_eq!(
        l.receive(&transition(1, 101, 0.5)).unwrap(),
        inference::learner::Received::Duplicate
    );
    l.receive(&transition(2, 102, 1.0)).unwrap();
    assert_eq!(l.ack().persisted_through, 4);
    // Train two of the four; the other two stay pending across the restart.
    assert_eq!(l.train_next(&model).unwrap(), Some(0));
    assert_eq!(l.train_next(&model).unwrap(), Some(1));
    assert_eq!(
        l.ack().trained_updates,
        4,
        "each: the transition + 1 replayed"
    );
    assert!(dir.join("checkpoints/latest.safetensors").exists());
    assert!(dir.join("checkpoints/iter_000002.json").exists());
    let weights = model.tensors()["head2.weight"]
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    drop(l);

    let fresh = QModel::new(
        &ModelConfig {
            seed: 5,
            ..ModelConfig::default()
        },
        40,
        40,
    )
    .unwrap();
    let mut r = Learner::open(&cfg, &fresh, serde_json::Value::Null).unwrap();
    let resumed = fresh.tensors()["head2.weight"]
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(
        weights, resumed,
        "weights restored from the latest checkpoint"
    );
    assert_eq!(r.memory.len(), 4);
    assert_eq!(r.ack().persisted_through, 4);
    assert_eq!(r.ack().trained_updates, 4);
    assert_eq!(
        r.receive(&transition(2, 102, 1.0)).unwrap(),
        inference::learner::Received::Duplicate
    );
    // The untrained ones are trained after the restart, heightmaps read back from the PNGs.
    assert_eq!(r.train_next(&fresh).unwrap(), Some(3));
    assert_eq!(r.train_next(&fresh).unwrap(), Some(2));
    assert_eq!(r.train_next(&fresh).unwrap(), None);
    assert_eq!(r.ack().trained_updates, 8);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_padded_views_a_corner_action_is_trained() {
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let mut l = Learner::open(&LearningConfig::default(), &model, serde_json::Value::Null).unwrap();
    l.observe_heightmap(100, heightmap(0)).unwrap();
    let mut corner = transition(0, 100, 0.0);
    corner.action = action(4, 0, 0);
    l.receive(&corner).unwrap();
    assert_eq!(l.train_next(&model).unwrap(), Some(0));
    assert_eq!(l.ack().trained_updates, 1);
}

#[test]
fn an_action_outside_the_view_or_range_is_kept_but_not_trained() {
    // The unpadded layout of older models cuts the corners off oblique rotations.
    let unpadded = ModelConfig {
        pad_rotations: false,
        ..ModelConfig::default()
    };
    let model = QModel::new(&unpadded, 40, 40).unwrap();
    let mut l = Learner::open(&LearningConfig::default(), &model, serde_json::Value::Null).unwrap();
    l.observe_heightmap(100, heightmap(0)).unwrap();
    let mut corner = transition(0, 100, 0.0);
    // Rotation 4 (45°) cannot see the corner pixel.
    corner.action = action(4, 0, 0);
    let mut wild = transition(1, 100, 0.0);
    wild.action = action(99, 1000, 0);
    l.receive(&corner).unwrap();
    l.receive(&wild).unwrap();
    assert_eq!(l.train_next(&model).unwrap(), Some(0));
    assert_eq!(l.train_next(&model).unwrap(), Some(1));
    assert_eq!(l.ack().persisted_through, 2);
    assert_eq!(l.ack().trained_updates, 0);
}

#[test]
fn a_transition_with_an_unseen_q_survives_a_restart() {
    let dir = temp_dir("unseen");
    let cfg = LearningConfig {
        session_dir: dir.display().to_string(),
        ..Default::default()
    };
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let mut l = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
    l.observe_heightmap(100, heightmap(0)).unwrap();
    let mut t = transition(0, 100, 1.0);
    // The network cannot see this pixel: Q there is −∞, written to JSON as null.
    t.predicted_q = f32::NEG_INFINITY;
    t.next_max_q = f32::NAN;
    l.receive(&t).unwrap();
    l.receive(&transition(1, 100, 0.0)).unwrap();
    drop(l);
    let r = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
    assert_eq!(r.memory.len(), 2, "the replay memory must come back whole");
    assert_eq!(r.ack().persisted_through, 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_untrainable_transition_is_never_the_replays_favourite() {
    let mut corner = transition(0, 100, 1.0);
    corner.predicted_q = f32::NEG_INFINITY;
    assert_eq!(
        inference::learner::finite_surprise(corner.predicted_q - 1.0),
        0.0
    );
    assert_eq!(inference::learner::finite_surprise(f32::NAN), 0.0);
    assert_eq!(inference::learner::finite_surprise(-0.25), 0.25);
}

#[test]
fn with_mirror_augmentation_a_grasp_trains_on_both_sides_and_a_bad_one_still_does_not() {
    let cfg = LearningConfig {
        mirror_augmentation: true,
        replay_updates_per_iteration: 0,
        ..Default::default()
    };
    let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
    let mut l = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
    // A scene that is not its own mirror image: a block above the centre line.
    let mut hm = HeightmapData::uniform(40, 40, 60, 0.0);
    for r in 5..12 {
        for c in 14..24 {
            hm.depth[r * 40 + c] = 0.03;
        }
    }
    l.observe_heightmap(100, hm.clone()).unwrap();
    let held = |it: u64, rotation: u32| Transition {
        action: action(rotation, 8, 18),
        outcome: outcome::CONTACT | outcome::HELD | outcome::PLACED,
        ..transition(it, 100, 1.0)
    };
    for it in 0..60 {
        l.receive(&held(it, 3)).unwrap();
        assert_eq!(l.train_next(&model).unwrap(), Some(it));
    }
    assert_eq!(l.ack().trained_updates, 60);
    // Trained on the grasp and on its mirror image, both are near the label.
    let mirrored = inference::mirror::mirrored_heightmap(&hm);
    let q = |hm: &HeightmapData, rotation: usize, row: usize| {
        model
            .q_at(hm.view(), 0, rotation, row, 18, false)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()[0]
    };
    let (own, mirror) = (q(&hm, 3, 8), q(&mirrored, 13, 31));
    // (Without the augmentation the mirrored grasp scores 0.66 here.)
    assert!(
        (own - 1.0).abs() < 0.2 && (mirror - 1.0).abs() < 0.2,
        "Q {own} and mirrored {mirror}"
    );
    // Out of range on either side: kept, never trained.
    let mut wild = transition(60, 100, 0.0);
    wild.action = action(99, 1000, 0);
    l.receive(&wild).unwrap();
    assert_eq!(l.train_next(&model).unwrap(), Some(60));
    assert_eq!(l.ack().trained_updates, 60);
}
