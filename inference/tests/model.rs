use inference::checkpoint;
use inference::optim::SgdParams;
use inference::rotation::INVALID_Q;
use inference::{HeightmapData, QModel};
use ipc_types::config::ModelConfig;

fn scene(rows: usize, cols: usize) -> HeightmapData {
    let mut hm = HeightmapData::uniform(rows, cols, 80, 0.0);
    // One block: 12 × 20 cells, 4 cm tall, red.
    for r in rows / 2 - 6..rows / 2 + 6 {
        for c in cols / 3 - 10..cols / 3 + 10 {
            hm.depth[r * cols + c] = 0.04;
            hm.color[(r * cols + c) * 3] = 220;
        }
    }
    hm
}

#[test]
fn qmaps_have_one_map_per_rotation_at_heightmap_resolution() {
    let model = QModel::new(&ModelConfig::default(), 224, 224).unwrap();
    let q = model.infer(scene(224, 224).view()).unwrap();
    assert_eq!(
        (q.num_rotations, q.rows, q.cols, q.values.len()),
        (16, 224, 224, 16 * 224 * 224)
    );
    // Padded views (the default): every rotation sees every pixel, corners included.
    assert!(q.values.iter().all(|v| v.is_finite()));
    assert!(q.get(0, 4, 0, 0).is_finite());
    // The unpadded layout of older models: the 45° rotation loses the corners.
    let unpadded = QModel::new(
        &ModelConfig {
            pad_rotations: false,
            ..ModelConfig::default()
        },
        224,
        224,
    )
    .unwrap();
    let u = unpadded.infer(scene(224, 224).view()).unwrap();
    assert!(u.values[..224 * 224].iter().all(|v| v.is_finite()));
    assert_eq!(u.get(0, 4, 0, 0), INVALID_Q);
    assert!(u.get(0, 4, 112, 112).is_finite());
    let b = q.best().unwrap();
    let (i, r, c, best) = (b.rotation, b.row, b.col, b.q);
    assert!(i < 16 && r < 224 && c < 224 && best.is_finite());
    assert_eq!(q.get(0, i, r, c), best);
    assert!(q
        .values
        .iter()
        .filter(|v| v.is_finite())
        .all(|v| *v <= best));
}

#[test]
fn one_gradient_step_at_one_pixel_moves_q_there_toward_the_target_and_barely_elsewhere() {
    let (rows, cols) = (96, 96);
    let model = QModel::new(&ModelConfig::default(), rows, cols).unwrap();
    let hm = scene(rows, cols);
    let (rot, row, col) = (3usize, rows / 2, cols / 3);
    // Q of the whole map of that rotation, unrotated, train-mode (batch statistics) so the
    // BatchNorm running-stat update of the step does not blur the comparison.
    let map = |m: &QModel| -> Vec<f32> {
        let pixels = m.normalised_pixels(hm.view());
        let batch = m.rotated_batch(&pixels, &[rot]).unwrap();
        let out = inference::ops::to_vec_f32(&m.forward(&batch, true).unwrap()).unwrap();
        let mut back = vec![0f32; rows * cols];
        m.rotations.unrotate_map(rot, &out, &mut back);
        back
    };
    let before = map(&model);
    let q0 = before[row * cols + col];
    let target = q0 + 1.0;
    // The default learning rate of `learning.learning_rate`.
    let mut opt = model.sgd(SgdParams {
        learning_rate: 1e-4,
        momentum: 0.0,
        weight_decay: 0.0,
    });
    let step = model
        .train_step(&mut opt, hm.view(), 0, rot, row, col, target)
        .unwrap();
    assert!(
        (step.predicted - q0).abs() < 1e-4,
        "the step saw the same Q: {} vs {q0}",
        step.predicted
    );
    let after = map(&model);
    let moved = after[row * cols + col] - q0;
    assert!(moved > 0.0, "Q moved toward the target: {moved}");
    assert!(moved < 1.0, "no overshoot past the target: {moved}");
    let mut far = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let d = r.abs_diff(row).max(c.abs_diff(col));
            if d >= 30 && before[r * cols + c].is_finite() {
                far.push((after[r * cols + c] - before[r * cols + c]).abs());
            }
        }
    }
    let mean_far = far.iter().sum::<f32>() / far.len() as f32;
    eprintln!("Δ at the pixel {moved:.5}, mean |Δ| ≥ 30 cells away {mean_far:.5}");
    assert!(
        mean_far < 0.1 * moved,
        "far pixels changed {mean_far} vs {moved} at the pixel"
    );
}

#[test]
fn checkpoint_round_trip_is_bit_exact_and_training_resumes_identically() {
    let (rows, cols) = (48, 48);
    let cfg = ModelConfig::default();
    let hm = scene(rows, cols);
    let a = QModel::new(&cfg, rows, cols).unwrap();
    let mut opt_a = a.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.9,
        weight_decay: 2e-5,
    });
    for k in 0..3 {
        a.train_step(&mut opt_a, hm.view(), 0, k, 24, 16, 1.0)
            .unwrap();
    }
    let dir = std::env::temp_dir().join(format!("qpick-ckpt-{}", std::process::id()));
    let stem = dir.join("latest");
    let mut meta = checkpoint::meta_for(&a, 3);
    meta.metrics = serde_json::json!({"loss": 0.5});
    checkpoint::save(&stem, &a, &opt_a, meta.clone()).unwrap();

    let b = QModel::new(
        &ModelConfig {
            seed: 99,
            ..cfg.clone()
        },
        rows,
        cols,
    )
    .unwrap();
    let mut opt_b = b.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.9,
        weight_decay: 2e-5,
    });
    let bits = |t: &candle_core::Tensor| -> Vec<u32> {
        t.flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|v| v.to_bits())
            .collect()
    };
    let ta = a.tensors();
    assert_ne!(
        bits(&ta["stem.conv.weight"]),
        bits(&b.tensors()["stem.conv.weight"]),
        "different seeds differ"
    );
    let got = checkpoint::load(&stem, &b, &mut opt_b).unwrap();
    assert_eq!(got.iteration, 3);
    assert_eq!(got.metrics, meta.metrics);
    assert_eq!(got.optimizer_steps, 3);
    let tb = b.tensors();
    assert_eq!(ta.len(), tb.len());
    assert!(
        ta.keys().any(|k| k.ends_with("running_var")),
        "BatchNorm statistics are saved"
    );
    for (k, v) in &ta {
        assert_eq!(bits(v), bits(&tb[k]), "{k}");
    }
    assert_eq!(opt_a.buffers.len(), opt_b.buffers.len());
    assert!(!opt_a.buffers.is_empty());
    for (k, v) in &opt_a.buffers {
        assert_eq!(bits(v), bits(&opt_b.buffers[k]), "momentum {k}");
    }
    // Resume: the same next step on both gives bit-identical weights.
    a.train_step(&mut opt_a, hm.view(), 0, 5, 20, 20, 0.5)
        .unwrap();
    b.train_step(&mut opt_b, hm.view(), 0, 5, 20, 20, 0.5)
        .unwrap();
    for (k, v) in &a.tensors() {
        assert_eq!(bits(v), bits(&b.tensors()[k]), "after resume {k}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn twin_rotation_is_trained_with_360_degree_coverage() {
    let cfg = ModelConfig {
        rotation_span_deg: 360.0,
        ..ModelConfig::default()
    };
    let model = QModel::new(&cfg, 48, 48).unwrap();
    let q = model
        .q_at(scene(48, 48).view(), 0, 2, 24, 16, false)
        .unwrap();
    assert_eq!(q.dims(), &[2], "rotation 2 and its twin 10");
    let half = QModel::new(&ModelConfig::default(), 48, 48).unwrap();
    assert_eq!(
        half.q_at(scene(48, 48).view(), 0, 2, 24, 16, false)
            .unwrap()
            .dims(),
        &[1]
    );
}

#[test]
fn wrong_heightmap_size_is_an_error_not_a_panic() {
    let model = QModel::new(&ModelConfig::default(), 48, 48).unwrap();
    let err = model.infer(scene(40, 48).view()).unwrap_err().to_string();
    assert!(err.contains("expects 48×48"), "{err}");
}

/// The fast ops (convolutions, batch norms, depth-to-space, the bounded join) against candle's
/// own on a shipped model's Q-maps: the same values within 1e-4 of their scale and the same
/// best grasp.
fn q_maps_match_candle_s(name: &str) {
    use inference::optim::SgdParams;
    let stem = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name);
    let meta = ipc_types::records::checkpoint::read_meta(&stem).unwrap();
    let config = ModelConfig {
        backbone: meta.backbone,
        pad_rotations: meta.pad_rotations,
        push: meta.push,
        ..ModelConfig::default()
    };
    let model = QModel::new(&config, 224, 224).unwrap();
    let mut opt = model.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.9,
        weight_decay: 0.0,
    });
    checkpoint::load(&stem, &model, &mut opt).unwrap();
    let hm = scene(224, 224);
    let fast = model.infer(hm.view()).unwrap();
    let reference = inference::conv::with_candle_reference(|| model.infer(hm.view())).unwrap();
    let scale = reference
        .values
        .iter()
        .filter(|v| v.is_finite())
        .fold(0f32, |m, v| m.max(v.abs()));
    let worst = fast
        .values
        .iter()
        .zip(&reference.values)
        .filter(|(a, b)| a.is_finite() || b.is_finite())
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        worst <= 1e-4 * scale.max(1.0),
        "{name}: max |Δq| {worst} (scale {scale})"
    );
    assert_eq!(
        fast.best().map(|b| (b.rotation, b.row, b.col)),
        reference.best().map(|b| (b.rotation, b.row, b.col)),
        "{name}"
    );
}

#[test]
fn the_shipped_models_q_maps_are_unchanged_by_the_fast_convolutions() {
    q_maps_match_candle_s("qpick-light");
}

#[test]
fn the_shipped_refine_bounded_models_q_maps_are_unchanged_by_the_fast_ops() {
    q_maps_match_candle_s("qpick");
}

#[test]
fn a_push_head_gives_three_map_sets_trains_its_own_channel_and_its_checkpoint_says_so() {
    let (rows, cols) = (48, 48);
    let cfg = ModelConfig {
        push: true,
        ..ModelConfig::default()
    };
    let model = QModel::new(&cfg, rows, cols).unwrap();
    let hm = scene(rows, cols);
    let q = model.infer(hm.view()).unwrap();
    assert_eq!(
        (q.num_primitives, q.values.len()),
        (3, 3 * 16 * rows * cols)
    );
    let best = q.best().unwrap();
    assert_eq!(
        q.get(best.primitive, best.rotation, best.row, best.col),
        best.q
    );
    assert!(q
        .values
        .iter()
        .filter(|v| v.is_finite())
        .all(|v| *v <= best.q));
    let grasp_best = q.best_in(0..1).unwrap();
    assert_eq!(grasp_best.primitive, 0);

    // A push update moves the push Q at its pixel, not the grasp Q there (train-mode Q, as
    // the step sees it: the BatchNorm running statistics the steps update do not blur it).
    let (p, rot, row, col) = (1usize, 5usize, rows / 2, cols / 3);
    let mut opt = model.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.0,
        weight_decay: 0.0,
    });
    let q_train = |prim: usize| -> f32 {
        let t = model.q_at(hm.view(), prim, rot, row, col, true).unwrap();
        t.to_vec1::<f32>().unwrap()[0]
    };
    let before = (q_train(p), q_train(0));
    for _ in 0..5 {
        model
            .train_step(&mut opt, hm.view(), p, rot, row, col, before.0 + 1.0)
            .unwrap();
    }
    let push_moved = q_train(p) - before.0;
    let grasp_moved = (q_train(0) - before.1).abs();
    assert!(
        push_moved > 0.0,
        "push Q moved toward its target: {push_moved}"
    );
    assert!(
        grasp_moved < 0.5 * push_moved,
        "the grasp Q moved {grasp_moved}, the push Q {push_moved}"
    );
    assert!(
        model.q_at(hm.view(), 3, 0, row, col, false).is_err(),
        "no 4th channel"
    );

    // The sidecar says push; a grasp-only model refuses it with a clear error.
    let dir = std::env::temp_dir().join(format!("qpick-push-ckpt-{}", std::process::id()));
    let stem = dir.join("latest");
    let saved = model.infer(hm.view()).unwrap();
    checkpoint::save(&stem, &model, &opt, checkpoint::meta_for(&model, 5)).unwrap();
    assert!(
        ipc_types::records::checkpoint::read_meta(&stem)
            .unwrap()
            .push
    );
    let grasp_only = QModel::new(&ModelConfig::default(), rows, cols).unwrap();
    let mut opt_g = grasp_only.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.0,
        weight_decay: 0.0,
    });
    let err = checkpoint::load(&stem, &grasp_only, &mut opt_g).unwrap_err();
    assert!(format!("{err:#}").contains("model.push"), "{err:#}");
    let again = QModel::new(&cfg, rows, cols).unwrap();
    let mut opt_b = again.sgd(SgdParams {
        learning_rate: 1e-3,
        momentum: 0.0,
        weight_decay: 0.0,
    });
    checkpoint::load(&stem, &again, &mut opt_b).unwrap();
    let reloaded = again.infer(hm.view()).unwrap();
    assert!(
        reloaded.values == saved.values,
        "the reloaded push model infers differently"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
