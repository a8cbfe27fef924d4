//! Everything the episode needs besides the arm, over iceoryx2: camera trigger, heightmap and
//! proposal, transitions and their acknowledgements, sim-only scene control and the robot
//! dashboard.

use std::time::{Duration, Instant};

use ipc_types::config::Config;
use ipc_types::messages::{
    FixedText, HeightmapHeader, HeightmapView, ObjectTruth, ProposalHeader, RobotRequest,
    RobotRequestKind, RobotResponse, SimControlRequest, SimControlResponse, SimRequestKind,
};
use ipc_types::services;
use ipc_types::stage::StageRunner;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{bytes_as_f32, Bus, Client, Outbox, Receive, SliceInbox, SliceSample};

use crate::episode::{Environment, GroundTruth, Heightmap, Observation, TransitionRecord};
use crate::ipc_robot::{link_err, SLICE};
use crate::learner_link::LearnerLink;
use crate::servo::ServoError;

/// Longest wait for a scene reset or load (a 30-object drop settles in about a second).
const SIM_SCENE_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest wait for a ground-truth answer.
const SIM_QUERY_TIMEOUT: Duration = Duration::from_secs(5);
/// Longest wait for the robot dashboard's answer.
const DASHBOARD_TIMEOUT: Duration = Duration::from_secs(5);

/// Camera, perception, inference, learner and sim-control services.
pub struct IpcEnv<'b> {
    bus: &'b Bus,
    config: Config,
    /// The controller's stage: heartbeat counting and the fault tests' injected delay.
    stage: &'b StageRunner<'b>,
    trigger: Outbox<ipc_types::CameraTrigger>,
    heightmaps: SliceInbox<HeightmapHeader>,
    proposals: SliceInbox<ProposalHeader>,
    pub learner: LearnerLink,
    sim: Client<SimControlRequest, SimControlResponse>,
    dashboard: Client<RobotRequest, RobotResponse>,
    last_trigger: u64,
}

impl<'b> IpcEnv<'b> {
    pub fn open(stage: &'b StageRunner<'b>, config: &Config) -> anyhow::Result<Self> {
        let bus = stage.bus();
        Ok(Self {
            bus,
            config: config.clone(),
            stage,
            trigger: bus.outbox(&services::CAMERA_TRIGGER)?,
            heightmaps: bus.slice_inbox(&services::HEIGHTMAP)?,
            proposals: bus.slice_inbox(&services::PROPOSAL)?,
            learner: LearnerLink::open(
                bus,
                Duration::from_secs_f64(config.controller.ack_timeout_s),
            )?,
            sim: Client::open(bus, &services::SIM_REQUEST, &services::SIM_RESPONSE)?,
            dashboard: Client::open(bus, &services::ROBOT_REQUEST, &services::ROBOT_RESPONSE)?,
            last_trigger: 0,
        })
    }

    fn check_term(&self) -> Result<(), ServoError> {
        check_term(self.bus)
    }

    /// Drops acknowledged transitions; resends the rest when the ack is overdue.
    pub fn service_acks(&mut self) -> Result<(), ServoError> {
        self.learner.service_acks().map_err(link_err)
    }

    /// Sends a sim-only request and waits for its answer; `None` when none comes in time (no
    /// simulator: a real robot does not offer the service).
    pub fn sim_call(
        &mut self,
        req: SimControlRequest,
        timeout: Duration,
    ) -> Result<Option<SimControlResponse>, ServoError> {
        let (bus, learner) = (self.bus, &mut self.learner);
        let answer = self.sim.call(req, timeout, || {
            check_term(bus)?;
            learner.service_acks().map_err(link_err)
        })?;
        if answer.is_none() {
            tracing::warn!(
                kind = req.kind,
                "no answer from the sim-only control service within {timeout:?}"
            );
        }
        Ok(answer)
    }

    fn ground_truth_of(r: Option<SimControlResponse>) -> Result<GroundTruth, String> {
        match r {
            None => Err("no answer from the sim-only control service".into()),
            Some(r) if r.ok == 0 => Err(r.error.as_str().to_string()),
            Some(r) => Ok(GroundTruth {
                total: r.objects_total,
                in_workspace: r.objects_in_workspace,
                in_bin: r.objects_in_bin,
                elsewhere: r.objects_elsewhere,
            }),
        }
    }

    /// The objects of an answer (sim-only ground truth for the oracle ceiling).
    fn object_truth_of(r: Option<SimControlResponse>) -> Result<Vec<ObjectTruth>, String> {
        match r {
            None => Err("no answer from the sim-only control service".into()),
            Some(r) if r.ok == 0 => Err(r.error.as_str().to_string()),
            Some(r) => {
                if r.objects_total > r.object_count {
                    tracing::warn!(
                        total = r.objects_total,
                        reported = r.object_count,
                        "the simulator reports only some objects' ground truth"
                    );
                }
                Ok(r.truth().to_vec())
            }
        }
    }

    /// Sim-only, for the oracle ceiling in evaluation, never for a deployable policy: every
    /// object's pose and size, from a `GroundTruth` request (at most
    /// [`MAX_TRUTH_OBJECTS`](ipc_types::messages::MAX_TRUTH_OBJECTS)).
    /// The inner error says why there is no answer (no simulator, or it refused).
    pub fn object_truth(&mut self) -> Result<Result<Vec<ObjectTruth>, String>, ServoError> {
        let req = SimControlRequest {
            kind: SimRequestKind::GroundTruth as u32,
            ..Default::default()
        };
        Ok(Self::object_truth_of(
            self.sim_call(req, SIM_QUERY_TIMEOUT)?,
        ))
    }

    /// The episode keeps the heights past the sample's life (the grasp is planned on them).
    fn copy_heightmap(sample: &SliceSample<HeightmapHeader>) -> Result<Heightmap, String> {
        let view = HeightmapView::parse(sample.user_header(), sample.payload())
            .map_err(|e| e.to_string())?;
        Ok(Heightmap {
            rows: view.layout.rows,
            cols: view.layout.cols,
            cell_m: view.header.cell_m,
            workspace: view.header.workspace,
            depth: view.cells.depth.to_vec(),
        })
    }
}

impl Environment for IpcEnv<'_> {
    fn observe(&mut self) -> Result<Observation, ServoError> {
        let timeout = Duration::from_secs_f64(self.config.controller.frame_timeout_s);
        loop {
            let id = monotonic_ns().max(self.last_trigger + 1);
            self.last_trigger = id;
            self.trigger
                .send(ipc_types::CameraTrigger {
                    trigger_id: id,
                    stamp_ns: monotonic_ns(),
                })
                .map_err(link_err)?;
            let deadline = Instant::now() + timeout;
            let mut heightmap: Option<Heightmap> = None;
            let mut proposal: Option<(ProposalHeader, Vec<f32>)> = None;
            while Instant::now() < deadline {
                self.check_term()?;
                while let Some(s) = self.heightmaps.receive().map_err(link_err)? {
                    if s.user_header().trigger_id == id {
                        match Self::copy_heightmap(&s) {
                            Ok(h) => heightmap = Some(h),
                            Err(e) => tracing::warn!("bad heightmap: {e}"),
                        }
                    }
                }
                while let Some(s) = self.proposals.receive().map_err(link_err)? {
                    let mut h = *s.user_header();
                    if h.trigger_id != id {
                        continue;
                    }
                    h.stamps.proposal_received_ns = monotonic_ns();
                    let bytes = s.payload();
                    let q = if bytes.len() == h.qmaps_len() {
                        bytes_as_f32(bytes).map(|v| v.to_vec()).unwrap_or_default()
                    } else {
                        Vec::new()
                    };
                    proposal = Some((h, q));
                }
                if let (Some(hm), Some((p, q))) = (&heightmap, &proposal) {
                    self.stage.apply_injected_delay();
                    self.stage.count_handled();
                    return Ok(Observation {
                        trigger_id: id,
                        frame_id: p.source_frame_id,
                        heightmap: hm.clone(),
                        proposal: *p,
                        qmaps: q.clone(),
                        stamps: p.stamps,
                    });
                }
                self.service_acks()?;
                let left = deadline.saturating_duration_since(Instant::now());
                // Block on the proposal (it comes after the heightmap).
                if heightmap.is_some() {
                    self.proposals
                        .wait_for_message(left.min(SLICE))
                        .map_err(link_err)?;
                } else {
                    self.heightmaps
                        .wait_for_message(left.min(SLICE))
                        .map_err(link_err)?;
                }
            }
            tracing::warn!(
                trigger_id = id,
                got_heightmap = heightmap.is_some(),
                "no proposal within {timeout:?}: re-triggering"
            );
        }
    }

    fn publish(&mut self, rec: &TransitionRecord) -> Result<(), ServoError> {
        self.learner.publish(rec).map_err(link_err)
    }

    fn reset(&mut self, seed: u64) -> Result<bool, ServoError> {
        let req = SimControlRequest {
            kind: SimRequestKind::Reset as u32,
            object_count: self.config.controller.reset_object_count,
            seed,
            ..Default::default()
        };
        match self.sim_call(req, SIM_SCENE_TIMEOUT)? {
            Some(r) if r.ok != 0 => Ok(true),
            Some(r) => {
                tracing::warn!("scene reset refused: {}", r.error.as_str());
                Ok(false)
            }
            None => Ok(false),
        }
    }

    fn ask_operator(&mut self, message: &str) -> Result<(), ServoError> {
        let wait = Duration::from_secs_f64(self.config.controller.operator_wait_s);
        tracing::warn!(
            "OPERATOR: {message}; continuing in {:.0} s",
            wait.as_secs_f64()
        );
        let deadline = Instant::now() + wait;
        while Instant::now() < deadline {
            self.check_term()?;
            self.service_acks()?;
            std::thread::sleep(SLICE.min(deadline.saturating_duration_since(Instant::now())));
        }
        Ok(())
    }

    fn load_scene(&mut self, path: &str) -> Result<Result<GroundTruth, String>, ServoError> {
        let req = SimControlRequest {
            kind: SimRequestKind::LoadScene as u32,
            path: FixedText::new(path),
            ..Default::default()
        };
        if FixedText::new(path).as_str() != path {
            return Ok(Err(format!("scene path longer than 252 bytes: {path}")));
        }
        Ok(Self::ground_truth_of(
            self.sim_call(req, SIM_SCENE_TIMEOUT)?,
        ))
    }

    fn ground_truth(&mut self) -> Result<Result<GroundTruth, String>, ServoError> {
        let req = SimControlRequest {
            kind: SimRequestKind::GroundTruth as u32,
            ..Default::default()
        };
        Ok(Self::ground_truth_of(
            self.sim_call(req, SIM_QUERY_TIMEOUT)?,
        ))
    }

    fn object_truth(&mut self) -> Result<Result<Vec<ObjectTruth>, String>, ServoError> {
        IpcEnv::object_truth(self)
    }

    fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
        let request = RobotRequest {
            kind: RobotRequestKind::ClearProtectiveStop as u32,
            ..Default::default()
        };
        let bus = self.bus;
        let answer = self
            .dashboard
            .call(request, DASHBOARD_TIMEOUT, || check_term(bus))?;
        Ok(answer.is_some_and(|r| r.ok != 0))
    }
}

/// A termination request (SIGINT/SIGTERM) as the servo loop sees it.
fn check_term(bus: &Bus) -> Result<(), ServoError> {
    if bus.termination_requested() {
        Err(ServoError::Terminated)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::messages::object_shape;

    fn answer(ok: u8, objects: &[ObjectTruth]) -> SimControlResponse {
        let mut r = SimControlResponse {
            ok,
            objects_total: objects.len() as u32,
            objects_in_workspace: objects.len() as u32,
            object_count: objects.len() as u32,
            error: FixedText::new(if ok == 1 { "" } else { "refused" }),
            ..Default::default()
        };
        r.objects[..objects.len()].copy_from_slice(objects);
        r
    }

    #[test]
    fn object_truth_reads_the_answers_objects_and_counts_still_read() {
        let cube = ObjectTruth {
            position_m: [0.5, 0.0, 0.025],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            half_extents_m: [0.025; 3],
            shape: object_shape::CUBE,
            _pad: 0,
        };
        let brick = ObjectTruth {
            shape: object_shape::BRICK,
            half_extents_m: [0.05, 0.025, 0.025],
            ..cube
        };
        let r = answer(1, &[cube, brick]);
        assert_eq!(IpcEnv::object_truth_of(Some(r)), Ok(vec![cube, brick]));
        let gt = IpcEnv::ground_truth_of(Some(r)).unwrap();
        assert_eq!((gt.total, gt.in_workspace), (2, 2));
        assert_eq!(
            IpcEnv::object_truth_of(Some(answer(0, &[cube]))),
            Err("refused".to_string())
        );
        assert!(IpcEnv::object_truth_of(None).is_err());
        // A corrupt count reads no further than the array.
        let mut corrupt = r;
        corrupt.object_count = u32::MAX;
        assert_eq!(
            IpcEnv::object_truth_of(Some(corrupt)).map(|v| v.len()),
            Ok(ipc_types::messages::MAX_TRUTH_OBJECTS)
        );
    }
}
