//! The robot dashboard and sim-only control requests: what each asks and what is answered.

use std::path::Path;
use std::time::Instant;

use ipc_types::{
    FixedText, RobotRequest, RobotRequestKind, RobotResponse, SimControlRequest,
    SimControlResponse, SimRequestKind, MAX_TRUTH_OBJECTS,
};

use crate::scene::Scene;
use crate::servo::Robot;

/// Answers a robot dashboard request.
pub fn handle_robot_request(robot: &mut Robot, req: &RobotRequest) -> RobotResponse {
    let mut resp = RobotResponse {
        request_id: req.request_id,
        ..Default::default()
    };
    if req.kind == RobotRequestKind::ClearProtectiveStop as u32 {
        resp.ok = 1;
        if let Err(e) = robot.clear_protective_stop() {
            resp.error = FixedText::new(&e);
        } else {
            tracing::info!("protective stop cleared");
        }
    } else {
        resp.error = FixedText::new(&format!("unknown robot request kind {}", req.kind));
    }
    resp
}

/// Answers a sim-only control request.
pub fn handle_sim_request(robot: &mut Robot, req: &SimControlRequest) -> SimControlResponse {
    let mut resp = SimControlResponse {
        request_id: req.request_id,
        ..Default::default()
    };
    let outcome: Result<(), String> = if req.kind == SimRequestKind::Reset as u32 {
        let n = if req.object_count == 0 {
            robot.world.config().sim.default_object_count
        } else {
            req.object_count
        };
        if n > 200 {
            Err(format!("object_count {n} is above 200"))
        } else {
            let t = Instant::now();
            let packed = robot.world.reset_random(req.seed, n as usize);
            robot.after_reset();
            tracing::info!(seed = req.seed, objects = n, packed, took = ?t.elapsed(), "scene reset");
            Ok(())
        }
    } else if req.kind == SimRequestKind::LoadScene as u32 {
        match Scene::load(Path::new(req.path.as_str())) {
            Ok(scene) => {
                robot.world.load_scene(&scene);
                robot.after_reset();
                tracing::info!(path = req.path.as_str(), "scene loaded");
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        }
    } else if req.kind == SimRequestKind::GroundTruth as u32 {
        Ok(())
    } else {
        Err(format!("unknown sim request kind {}", req.kind))
    };
    let gt = robot.world.ground_truth();
    resp.objects_total = gt.total;
    resp.objects_in_workspace = gt.in_workspace;
    resp.objects_in_bin = gt.in_bin;
    resp.objects_elsewhere = gt.elsewhere;
    // Sim-only truth for evaluation and the oracle ceiling, never for a deployable policy.
    let truth = robot.world.object_truth();
    if truth.len() > MAX_TRUTH_OBJECTS {
        tracing::warn!(
            objects = truth.len(),
            "only the first {MAX_TRUTH_OBJECTS} objects' ground truth fits in the answer"
        );
    }
    for (slot, t) in resp.objects.iter_mut().zip(&truth) {
        *slot = *t;
    }
    resp.object_count = truth.len().min(MAX_TRUTH_OBJECTS) as u32;
    match outcome {
        Ok(()) => resp.ok = 1,
        Err(e) => {
            tracing::warn!("sim request {} refused: {e}", req.request_id);
            resp.error = FixedText::new(&e);
        }
    }
    resp
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::SimWorld;
    use ipc_types::messages::object_shape;
    use ipc_types::Config;
    use nalgebra::{Quaternion, UnitQuaternion};

    fn robot() -> Robot {
        Robot::new(SimWorld::new(&Config::default()).expect("default cell"))
    }

    fn request(kind: SimRequestKind, path: &str) -> SimControlRequest {
        SimControlRequest {
            request_id: 7,
            kind: kind as u32,
            path: FixedText::new(path),
            ..Default::default()
        }
    }

    #[test]
    fn loaded_scene_objects_come_back_with_poses_and_sizes() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/examples/all-shapes-03.toml");
        let path = path.to_str().expect("utf-8 path");
        let scene = Scene::load(Path::new(path)).expect("example scene");
        let mut robot = robot();
        let resp = handle_sim_request(&mut robot, &request(SimRequestKind::LoadScene, path));
        assert_eq!(resp.ok, 1, "{:?}", resp.error);
        assert_eq!(resp.object_count as usize, scene.objects.len());
        assert_eq!(resp.object_count, resp.objects_total);
        for (i, (t, o)) in resp.truth().iter().zip(&scene.objects).enumerate() {
            assert_eq!(object_shape::name(t.shape), o.shape.name(), "object {i}");
            let size = o.shape.size_m();
            for (got, full) in t.half_extents_m.iter().zip(size) {
                let want = (full * o.scale / 2.0) as f32;
                assert!((got - want).abs() < 1e-6, "object {i}: {t:?}");
            }
            // Settled where the file put it (a few mm of drop and slide at most).
            let [x, y, z] = t.position_m.map(f64::from);
            let (dx, dy) = (x - o.position_m[0], y - o.position_m[1]);
            assert!((dx * dx + dy * dy).sqrt() < 0.01, "object {i} at {x} {y}");
            assert!(z > 0.0 && z < o.position_m[2] + 0.01, "object {i} at z {z}");
            // Resting on its base: the object's z stays up, the centre at half its height.
            let [qx, qy, qz, qw] = t.orientation_xyzw.map(f64::from);
            let q = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
            let up = q * nalgebra::Vector3::z();
            assert!(up.z > 0.99, "object {i} tipped: {up:?}");
            assert!(
                (z - size[2] * o.scale / 2.0).abs() < 0.005,
                "object {i} at z {z}"
            );
            let yaw = q.euler_angles().2;
            assert!(
                (yaw - o.orientation_rpy[2]).abs() < 0.05,
                "object {i} yaw {yaw}"
            );
        }
        assert!(resp.objects[resp.truth().len()..]
            .iter()
            .all(|o| *o == Default::default()));

        // A plain ground-truth query reports the same objects.
        let again = handle_sim_request(&mut robot, &request(SimRequestKind::GroundTruth, ""));
        assert_eq!(again.ok, 1);
        assert_eq!(again.truth(), resp.truth());
    }

    #[test]
    fn refused_request_still_reports_the_scene() {
        let mut robot = robot();
        let resp = handle_sim_request(
            &mut robot,
            &request(SimRequestKind::LoadScene, "/nonexistent/scene.toml"),
        );
        assert_eq!(resp.ok, 0);
        assert_eq!((resp.object_count, resp.objects_total), (0, 0));
        let mut reset = request(SimRequestKind::Reset, "");
        reset.object_count = 3;
        reset.seed = 5;
        let resp = handle_sim_request(&mut robot, &reset);
        assert_eq!((resp.ok, resp.object_count, resp.objects_total), (1, 3, 3));
        let resp = handle_sim_request(
            &mut robot,
            &SimControlRequest {
                kind: 99,
                ..Default::default()
            },
        );
        assert_eq!((resp.ok, resp.object_count), (0, 3));
        assert!(resp
            .truth()
            .iter()
            .all(|t| t.shape != object_shape::UNKNOWN));
    }
}
