//! Tests of the `densenet121` backbone: torchvision name mapping, weight loading, output shape,
//! and finite-difference gradient checks of the ops candle lacks.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use inference::conv::with_candle_reference;
use inference::densenet::{
    avg_pool2x2, bilinear_matrix, load_pretrained, max_pool2d, upsample_bilinear2d,
    DenseNet121QNet, STEM_CONV,
};
use inference::QNetwork;
use rand::{Rng, SeedableRng};

/// torchvision 0.29's DenseNet-121 `state_dict` listing (a copy of shared/data's, committed so
/// that a clean clone tests against it).
fn tsv_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/densenet121_torchvision_params.tsv")
}

/// torchvision's state_dict entries: name → (dtype, shape).
fn torchvision_params() -> BTreeMap<String, (String, Vec<usize>)> {
    let path = tsv_path();
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut out = BTreeMap::new();
    for line in text.lines() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split('\t').collect();
        assert_eq!(cols.len(), 3, "bad TSV line {line:?}");
        let shape = if cols[2] == "scalar" {
            vec![]
        } else {
            cols[2]
                .split('x')
                .map(|d| d.parse().expect("shape dim"))
                .collect()
        };
        out.insert(cols[0].to_string(), (cols[1].to_string(), shape));
    }
    out
}

fn build(use_depth: bool) -> (VarMap, DenseNet121QNet) {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let net = DenseNet121QNet::new(vb, use_depth).expect("build densenet");
    (varmap, net)
}

fn var_shapes(varmap: &VarMap, prefix: &str) -> BTreeMap<String, Vec<usize>> {
    varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .filter(|(n, _)| n.starts_with(prefix))
        .map(|(n, v)| (n.clone(), v.dims().to_vec()))
        .collect()
}

fn get_var(varmap: &VarMap, name: &str) -> Tensor {
    varmap
        .data()
        .lock()
        .unwrap()
        .get(name)
        .unwrap_or_else(|| panic!("no var {name}"))
        .as_tensor()
        .clone()
}

fn to_vec(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn trunk_names_and_shapes_match_torchvision() {
    let tv = torchvision_params();
    assert_eq!(tv.len(), 727, "TSV should list 727 entries");
    let expected: BTreeMap<String, Vec<usize>> = tv
        .iter()
        .filter(|(n, _)| n.starts_with("features.") && !n.ends_with("num_batches_tracked"))
        .map(|(n, (dtype, shape))| {
            assert_eq!(dtype, "float32", "{n}");
            (n.clone(), shape.clone())
        })
        .collect();
    // 727 − 121 num_batches_tracked − 2 classifier.
    assert_eq!(expected.len(), 604);

    for use_depth in [true, false] {
        let (varmap, net) = build(use_depth);
        assert_eq!(net.uses_depth(), use_depth);
        let ours = var_shapes(&varmap, "features.");
        let names_ours: Vec<_> = ours.keys().collect();
        let names_tv: Vec<_> = expected.keys().collect();
        assert_eq!(
            names_ours, names_tv,
            "trunk names differ (use_depth={use_depth})"
        );
        for (name, shape) in &expected {
            if name == STEM_CONV {
                assert_eq!(shape, &vec![64, 3, 7, 7]);
                let c_in = if use_depth { 4 } else { 3 };
                assert_eq!(
                    ours[name],
                    vec![64, c_in, 7, 7],
                    "stem (use_depth={use_depth})"
                );
            } else {
                assert_eq!(&ours[name], shape, "{name}");
            }
        }
        // Everything else lives under the three non-torchvision prefixes.
        let all = var_shapes(&varmap, "");
        for name in all.keys() {
            let ok = name.starts_with("features.")
                || name.starts_with("head.")
                || name.starts_with("color_block.")
                || (use_depth && name.starts_with("depth_block."));
            assert!(ok, "unexpected variable {name}");
        }
    }
}

fn write_safetensors(tensors: &[(&str, Tensor)], name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("qpick-densenet-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let map: HashMap<String, Tensor> = tensors
        .iter()
        .map(|(n, t)| (n.to_string(), t.clone()))
        .collect();
    candle_core::safetensors::save(&map, &path).unwrap();
    path
}

#[test]
fn loads_a_torchvision_named_subset() {
    let dev = Device::Cpu;
    let (varmap, _net) = build(true);
    let stem = Tensor::randn(0f32, 1.0, (64, 3, 7, 7), &dev).unwrap();
    let norm0_w = Tensor::randn(0f32, 1.0, 64, &dev).unwrap();
    let l1_conv1 = Tensor::randn(0f32, 1.0, (128, 64, 1, 1), &dev).unwrap();
    let norm5_var = Tensor::rand(0.5f32, 2.0, 1024, &dev).unwrap();
    let head_before = to_vec(&get_var(&varmap, "head.conv0.weight"));
    let path = write_safetensors(
        &[
            (STEM_CONV, stem.clone()),
            ("features.norm0.weight", norm0_w.clone()),
            (
                "features.norm0.num_batches_tracked",
                Tensor::new(7i64, &dev).unwrap(),
            ),
            (
                "features.denseblock1.denselayer1.conv1.weight",
                l1_conv1.clone(),
            ),
            // f16 in the file is converted to the VarMap's f32.
            (
                "features.norm5.running_var",
                norm5_var.to_dtype(DType::F16).unwrap(),
            ),
            (
                "classifier.bias",
                Tensor::zeros(1000, DType::F32, &dev).unwrap(),
            ),
            (
                "head.conv0.weight",
                Tensor::zeros((256, 1024, 3, 3), DType::F32, &dev).unwrap(),
            ),
        ],
        "subset.safetensors",
    );
    let report = load_pretrained(&varmap, &path).expect("load subset");
    assert_eq!(
        report.loaded,
        vec![
            STEM_CONV.to_string(),
            "features.denseblock1.denselayer1.conv1.weight".into(),
            "features.norm0.weight".into(),
            "features.norm5.running_var".into(),
        ]
    );
    assert_eq!(
        report.skipped,
        vec![
            "classifier.bias".to_string(),
            "features.norm0.num_batches_tracked".into(),
            "head.conv0.weight".into(),
        ]
    );
    assert_eq!(report.missing.len(), 604 - 4);
    assert!(report.missing.contains(&"features.norm0.bias".to_string()));
    assert!(report.stem_adapted);

    // Values landed; the stem's depth channel is the RGB mean.
    let got_stem = get_var(&varmap, STEM_CONV);
    assert_eq!(got_stem.dims(), &[64, 4, 7, 7]);
    assert_eq!(to_vec(&got_stem.narrow(1, 0, 3).unwrap()), to_vec(&stem));
    let mean = stem.mean_keepdim(1).unwrap();
    assert_eq!(to_vec(&got_stem.narrow(1, 3, 1).unwrap()), to_vec(&mean));
    assert_eq!(
        to_vec(&get_var(&varmap, "features.norm0.weight")),
        to_vec(&norm0_w)
    );
    assert_eq!(
        to_vec(&get_var(
            &varmap,
            "features.denseblock1.denselayer1.conv1.weight"
        )),
        to_vec(&l1_conv1)
    );
    let v5 = to_vec(&get_var(&varmap, "features.norm5.running_var"));
    let v5_expected = to_vec(&norm5_var);
    assert!(v5
        .iter()
        .zip(&v5_expected)
        .all(|(a, b)| (a - b).abs() < 2e-3 * b.abs()));
    // The head is not the loader's business.
    assert_eq!(to_vec(&get_var(&varmap, "head.conv0.weight")), head_before);

    // A 3-channel net takes the stem unchanged.
    let (varmap3, _net3) = build(false);
    let report3 = load_pretrained(&varmap3, &path).expect("load subset into colour-only net");
    assert!(!report3.stem_adapted);
    assert_eq!(to_vec(&get_var(&varmap3, STEM_CONV)), to_vec(&stem));
}

#[test]
fn wrong_shape_errors_naming_the_tensor_and_writes_nothing() {
    let dev = Device::Cpu;
    let (varmap, _net) = build(true);
    let before = to_vec(&get_var(&varmap, "features.norm0.weight"));
    let bad = "features.denseblock2.denselayer3.norm1.weight";
    let path = write_safetensors(
        &[
            (
                "features.norm0.weight",
                Tensor::ones(64, DType::F32, &dev).unwrap(),
            ),
            (bad, Tensor::ones(100, DType::F32, &dev).unwrap()),
        ],
        "wrong_shape.safetensors",
    );
    let err = load_pretrained(&varmap, &path).expect_err("a wrong shape must fail");
    let msg = format!("{err:#}");
    assert!(msg.contains(bad), "{msg}");
    assert!(msg.contains("[192]") && msg.contains("[100]"), "{msg}");
    assert_eq!(to_vec(&get_var(&varmap, "features.norm0.weight")), before);

    // A stem with the wrong spatial size is not "adapted".
    let path = write_safetensors(
        &[(
            STEM_CONV,
            Tensor::ones((64, 3, 5, 5), DType::F32, &dev).unwrap(),
        )],
        "wrong_stem.safetensors",
    );
    let msg = format!("{:#}", load_pretrained(&varmap, &path).unwrap_err());
    assert!(
        msg.contains(STEM_CONV) && msg.contains("[64, 3, 5, 5]"),
        "{msg}"
    );

    // Not a safetensors file.
    let path = std::env::temp_dir().join(format!("qpick-densenet-garbage-{}", std::process::id()));
    std::fs::write(&path, b"not a safetensors file").unwrap();
    assert!(load_pretrained(&varmap, &path).is_err());
    assert!(load_pretrained(&varmap, std::path::Path::new("/nonexistent/x.safetensors")).is_err());
}

#[test]
fn output_shape_running_stats_and_gradient_flow() {
    let dev = Device::Cpu;
    let (varmap, net) = build(true);
    let x = Tensor::randn(0f32, 1.0, (1, 4, 64, 64), &dev).unwrap();
    let q = net.forward(&x, false).unwrap();
    assert_eq!(q.dims(), &[1, 1, 64, 64]);
    assert!(to_vec(&q).iter().all(|v| v.is_finite()));

    // A side that is not a multiple of 32 is padded inside and cropped back.
    let x2 = Tensor::randn(0f32, 1.0, (2, 4, 40, 72), &dev).unwrap();
    assert_eq!(net.forward(&x2, false).unwrap().dims(), &[2, 1, 40, 72]);
    assert!(net
        .forward(
            &Tensor::zeros((1, 3, 64, 64), DType::F32, &dev).unwrap(),
            false
        )
        .is_err());

    // Train mode updates running statistics held in the VarMap.
    let rm_before = to_vec(&get_var(&varmap, "features.norm0.running_mean"));
    let rv_before = to_vec(&get_var(&varmap, "head.norm1.running_var"));
    let q = net.forward(&x, true).unwrap();
    assert_ne!(
        to_vec(&get_var(&varmap, "features.norm0.running_mean")),
        rm_before
    );
    assert_ne!(
        to_vec(&get_var(&varmap, "head.norm1.running_var")),
        rv_before
    );

    // Gradient at one pixel reaches the residual blocks, the stem and the head.
    let loss = q
        .narrow(2, 20, 1)
        .unwrap()
        .narrow(3, 33, 1)
        .unwrap()
        .sum_all()
        .unwrap();
    let grads = loss.backward().unwrap();
    for name in [
        "color_block.conv1.weight",
        "depth_block.conv2.weight",
        STEM_CONV,
        "features.denseblock4.denselayer16.conv2.weight",
        "features.norm5.weight",
        "head.conv2.bias",
    ] {
        let v = get_var(&varmap, name);
        let g = grads
            .get(&v)
            .unwrap_or_else(|| panic!("no gradient for {name}"));
        let norm: f64 = to_vec(g).iter().map(|x| x * x).sum();
        assert!(norm > 0.0 && norm.is_finite(), "{name}: |g|² = {norm}");
    }
    // Running statistics are not trained.
    assert!(grads
        .get(&get_var(&varmap, "features.norm0.running_mean"))
        .is_none());

    // Colour-only variant ignores channel 3.
    let (_vm, net3) = build(false);
    let a = net3.forward(&x, false).unwrap();
    let x_other_depth = Tensor::cat(
        &[
            &x.narrow(1, 0, 3).unwrap(),
            &x.narrow(1, 3, 1).unwrap().affine(3.0, 1.0).unwrap(),
        ],
        1,
    )
    .unwrap();
    let b = net3.forward(&x_other_depth, false).unwrap();
    assert_eq!(to_vec(&a), to_vec(&b));
}

/// The fused convolutions and batch norms against candle's own ops, in inference mode (running
/// statistics away from their initial values) and in training mode.
#[test]
fn fused_ops_give_candle_s_values_in_both_modes() {
    let dev = Device::Cpu;
    let (varmap, net) = build(true);
    let x = Tensor::randn(0f32, 1.0, (2, 4, 64, 64), &dev).unwrap();
    for _ in 0..3 {
        net.forward(&x, true).unwrap();
    }
    let rel = |a: &Tensor, b: &Tensor| {
        let (a, b) = (to_vec(a), to_vec(b));
        let scale = b.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-6);
        a.iter()
            .zip(&b)
            .fold(0f64, |m, (x, y)| m.max((x - y).abs()))
            / scale
    };
    let ours = net.forward(&x, false).unwrap();
    let theirs = with_candle_reference(|| net.forward(&x, false)).unwrap();
    assert!(
        rel(&ours, &theirs) <= 1e-4,
        "inference: {}",
        rel(&ours, &theirs)
    );
    let mean_before = to_vec(&get_var(
        &varmap,
        "features.denseblock2.denselayer3.norm1.running_mean",
    ));
    let ours = net.forward(&x, true).unwrap();
    let mean_ours = to_vec(&get_var(
        &varmap,
        "features.denseblock2.denselayer3.norm1.running_mean",
    ));
    let theirs = with_candle_reference(|| net.forward(&x, true)).unwrap();
    // In training mode every one of the 120 batch norms re-normalises by its batch's own
    // statistics, summed in another order by the fused op than by candle's, so rounding grows
    // with depth: on random weights and inputs it exceeded 1e-4 in 3 of 15 runs, at most
    // 1.9e-4 (2026-12-21, before and after that day's changes). A wrong op is off by order one.
    assert!(
        rel(&ours, &theirs) <= 1e-3,
        "training: {}",
        rel(&ours, &theirs)
    );
    assert_ne!(
        mean_ours, mean_before,
        "training mode updates the running statistics"
    );
}

// ------------------------------------------------------------------------------------------
// Finite-difference gradient checks (f64).
// ------------------------------------------------------------------------------------------

fn rand_tensor(rng: &mut rand::rngs::StdRng, shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    let data: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
}

/// Checks d(sum(w ⊙ f(x)))/dx from autograd against central differences.
fn check_gradient(f: &dyn Fn(&Tensor) -> Tensor, x0: &Tensor, seed: u64) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let y0 = f(x0);
    let w = rand_tensor(&mut rng, y0.dims());
    let loss = |x: &Tensor| -> f64 {
        (f(x) * &w)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
    };
    let var = Var::from_tensor(x0).unwrap();
    let l = (f(var.as_tensor()) * &w).unwrap().sum_all().unwrap();
    let grads = l.backward().unwrap();
    let analytic = to_vec(grads.get(var.as_tensor()).expect("gradient"));
    let base = to_vec(x0);
    let eps = 1e-6;
    let mut max_err = 0.0f64;
    for i in 0..base.len() {
        let mut p = base.clone();
        p[i] += eps;
        let mut m = base.clone();
        m[i] -= eps;
        let tp = Tensor::from_vec(p, x0.dims(), &Device::Cpu).unwrap();
        let tm = Tensor::from_vec(m, x0.dims(), &Device::Cpu).unwrap();
        let numeric = (loss(&tp) - loss(&tm)) / (2.0 * eps);
        let err = (numeric - analytic[i]).abs();
        assert!(
            err < 1e-6 * (1.0 + numeric.abs()),
            "element {i}: analytic {} vs numeric {numeric}",
            analytic[i]
        );
        max_err = max_err.max(err);
    }
    assert!(max_err.is_finite());
}

/// Naive max-pool with −∞ padding, PyTorch semantics.
fn naive_max_pool(x: &Tensor, k: usize, s: usize, p: usize) -> Vec<f64> {
    let (b, c, h, w) = x.dims4().unwrap();
    let v = to_vec(x);
    let ho = (h + 2 * p - k) / s + 1;
    let wo = (w + 2 * p - k) / s + 1;
    let mut out = Vec::new();
    for bc in 0..b * c {
        for oy in 0..ho {
            for ox in 0..wo {
                let mut m = f64::NEG_INFINITY;
                for dy in 0..k {
                    for dx in 0..k {
                        let iy = (oy * s + dy) as isize - p as isize;
                        let ix = (ox * s + dx) as isize - p as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                            m = m.max(v[bc * h * w + iy as usize * w + ix as usize]);
                        }
                    }
                }
                out.push(m);
            }
        }
    }
    out
}

#[test]
fn max_pool_forward_matches_reference_and_gradient_matches_finite_differences() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    // Odd and even sizes, the stem's 3/2/1 window and others.
    for (shape, k, s, p) in [
        ([1usize, 2, 7, 9], 3usize, 2usize, 1usize),
        ([2, 1, 8, 6], 3, 2, 1),
        ([1, 1, 6, 7], 2, 2, 0),
        ([1, 2, 5, 5], 3, 1, 1),
        ([1, 1, 9, 8], 3, 3, 0),
    ] {
        let x = rand_tensor(&mut rng, &shape);
        let y = max_pool2d(&x, k, s, p).unwrap();
        let ho = (shape[2] + 2 * p - k) / s + 1;
        let wo = (shape[3] + 2 * p - k) / s + 1;
        assert_eq!(
            y.dims(),
            &[shape[0], shape[1], ho, wo],
            "{shape:?} k{k} s{s} p{p}"
        );
        assert_eq!(
            to_vec(&y),
            naive_max_pool(&x, k, s, p),
            "{shape:?} k{k} s{s} p{p}"
        );
        check_gradient(&|t| max_pool2d(t, k, s, p).unwrap(), &x, 5);
    }
    // Agrees with candle's own where candle's is defined (k = s, no padding).
    let x = rand_tensor(&mut rng, &[1, 3, 8, 8]);
    assert_eq!(
        to_vec(&max_pool2d(&x, 2, 2, 0).unwrap()),
        to_vec(&x.max_pool2d(2).unwrap())
    );
    // The gradient of the stem's window sums to the upstream gradient (each output has one argmax).
    let x = rand_tensor(&mut rng, &[1, 1, 8, 8]);
    let v = Var::from_tensor(&x).unwrap();
    let g = max_pool2d(v.as_tensor(), 3, 2, 1)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let total: f64 = to_vec(g.get(v.as_tensor()).unwrap()).iter().sum();
    assert!((total - 16.0).abs() < 1e-12, "{total}");
}

#[test]
fn bilinear_upsampling_matches_pytorch_convention_and_finite_differences() {
    // PyTorch: interpolate([[0, 1]], scale_factor=2, mode="bilinear") → [0, 0.25, 0.75, 1].
    let m = bilinear_matrix(2, 4);
    let row = |o: usize| m[o * 2] * 0.0 + m[o * 2 + 1] * 1.0;
    assert_eq!(
        (0..4).map(row).collect::<Vec<_>>(),
        vec![0.0, 0.25, 0.75, 1.0]
    );
    // Rows sum to 1.
    for (i, o) in [(7usize, 224usize), (3, 5), (4, 4), (5, 3)] {
        let m = bilinear_matrix(i, o);
        for r in 0..o {
            let s: f64 = m[r * i..(r + 1) * i].iter().sum();
            assert!((s - 1.0).abs() < 1e-12);
        }
    }

    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let x = rand_tensor(&mut rng, &[2, 2, 3, 4]);
    // Forward agrees with candle's (forward-only) upsample_bilinear2d, align_corners = false.
    let ours = upsample_bilinear2d(&x, 96, 128).unwrap();
    assert_eq!(ours.dims(), &[2, 2, 96, 128]);
    let x32 = x.to_dtype(DType::F32).unwrap();
    let candle_ref = x32.upsample_bilinear2d(96, 128, false).unwrap();
    let d = to_vec(&ours)
        .iter()
        .zip(to_vec(&candle_ref))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-5, "max |ours − candle| = {d}");
    // ×32 as the network uses it, and a non-integer factor.
    let x = rand_tensor(&mut rng, &[1, 1, 2, 3]);
    check_gradient(&|t| upsample_bilinear2d(t, 64, 96).unwrap(), &x, 1);
    let x = rand_tensor(&mut rng, &[1, 2, 3, 4]);
    check_gradient(&|t| upsample_bilinear2d(t, 7, 5).unwrap(), &x, 2);
}

#[test]
fn avg_pool_refuses_odd_sizes_and_gradient_matches_finite_differences() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let x = rand_tensor(&mut rng, &[1, 2, 6, 4]);
    check_gradient(&|t| avg_pool2x2(t).unwrap(), &x, 4);
    assert!(avg_pool2x2(&rand_tensor(&mut rng, &[1, 1, 7, 4])).is_err());
    assert!(avg_pool2x2(&rand_tensor(&mut rng, &[1, 1, 4, 5])).is_err());
}

#[test]
fn inference_in_groups_of_views_gives_each_view_s_own_q_map() {
    // More views than one inference pass takes: the groups (4 + 2) give what each view alone
    // gives; training mode takes the batch whole (its batch norm sees every view).
    let dev = Device::Cpu;
    let (_varmap, net) = build(true);
    let n = inference::densenet::INFERENCE_VIEWS_PER_PASS + 2;
    let x = Tensor::randn(0f32, 1.0, (n, 4, 32, 32), &dev).unwrap();
    let all = net.forward(&x, false).unwrap();
    assert_eq!(all.dims(), &[n, 1, 32, 32]);
    for v in 0..n {
        let alone = to_vec(&net.forward(&x.narrow(0, v, 1).unwrap(), false).unwrap());
        let grouped = to_vec(&all.narrow(0, v, 1).unwrap());
        let worst = alone
            .iter()
            .zip(&grouped)
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 1e-5, "view {v}: {worst}");
    }
}
