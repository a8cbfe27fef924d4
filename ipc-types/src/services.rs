//! Service names and their quality of service. Every name derives from one deployment prefix
//! (`deployment.prefix` in the config), so deployments and tests never share services.
//!
//! A [`Topic<P, H>`] ties a service to what it carries: `P` the payload type (a fixed-size
//! message, or `[u8]` for a laid-out byte payload) and `H` its user header. Opening a port
//! with the wrong type is then a compile error rather than a run-time layout mismatch.

use std::marker::PhantomData;

use crate::messages::{
    CameraTrigger, FrameHeader, Heartbeat, HeightmapHeader, ProposalHeader, RobotRequest,
    RobotResponse, RobotState, ServoCommand, SimControlRequest, SimControlResponse, Transition,
    TransitionAck,
};

/// A topic's name and the QoS every process opens it with (they must agree).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    /// Name below the prefix, e.g. `robot/state`.
    pub leaf: &'static str,
    /// Samples a subscriber keeps before the oldest is overwritten.
    pub buffer: usize,
    /// Samples a late subscriber receives on connect.
    pub history: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Part of the robot/camera seam (a hardware driver offers it) rather than internal.
    pub robot_seam: bool,
    /// Offered only by the simulator.
    pub sim_only: bool,
}

/// Marks what a topic carries without owning one (a function pointer type: `Send`, `Sync`,
/// `Copy` whatever `P` and `H` are).
type Carries<P, H> = PhantomData<fn() -> (Box<P>, H)>;

/// A pub-sub topic carrying payload `P` behind user header `H`.
pub struct Topic<P: ?Sized, H = ()> {
    pub spec: TopicSpec,
    _carries: Carries<P, H>,
}

/// A topic whose payload is a byte layout described by its header (frames, heightmaps, Q-maps).
pub type SliceTopic<H> = Topic<[u8], H>;

impl<P: ?Sized, H> Clone for Topic<P, H> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<P: ?Sized, H> Copy for Topic<P, H> {}

impl<P: ?Sized, H> std::fmt::Debug for Topic<P, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Topic({})", self.spec.leaf)
    }
}

impl<P: ?Sized, H> std::ops::Deref for Topic<P, H> {
    type Target = TopicSpec;
    fn deref(&self) -> &TopicSpec {
        &self.spec
    }
}

const fn spec(leaf: &'static str, buffer: usize, max_publishers: usize) -> TopicSpec {
    TopicSpec {
        leaf,
        buffer,
        history: 0,
        max_publishers,
        max_subscribers: 8,
        robot_seam: false,
        sim_only: false,
    }
}

const fn seam(mut t: TopicSpec) -> TopicSpec {
    t.robot_seam = true;
    t
}

const fn sim_only(mut t: TopicSpec) -> TopicSpec {
    t.sim_only = true;
    t
}

const fn typed<P: ?Sized, H>(spec: TopicSpec) -> Topic<P, H> {
    Topic {
        spec,
        _carries: PhantomData,
    }
}

/// Robot state at the servo rate (robot → controller, profiler).
pub const ROBOT_STATE: Topic<RobotState> = typed(seam(spec("robot/state", 4, 1)));
/// Servo set-points (controller → robot).
pub const SERVO_COMMAND: Topic<ServoCommand> = typed(seam(spec("robot/command", 4, 2)));
/// Robot dashboard requests such as clearing a protective stop.
pub const ROBOT_REQUEST: Topic<RobotRequest> = typed(seam(spec("robot/request", 4, 4)));
pub const ROBOT_RESPONSE: Topic<RobotResponse> = typed(seam(spec("robot/response", 4, 1)));
/// Camera trigger (controller → camera).
pub const CAMERA_TRIGGER: Topic<CameraTrigger> = typed(seam(spec("camera/trigger", 4, 4)));
/// RGB-D frames (camera → perception), laid out by [`crate::messages::FrameLayout`].
pub const CAMERA_FRAME: SliceTopic<FrameHeader> = typed(seam(spec("camera/frame", 2, 1)));
/// Heightmaps (perception → inference, controller), laid out by
/// [`crate::messages::HeightmapLayout`].
pub const HEIGHTMAP: SliceTopic<HeightmapHeader> = typed(spec("perception/heightmap", 4, 1));
/// Grasp proposals with their Q-maps as f32 (inference → controller).
pub const PROPOSAL: SliceTopic<ProposalHeader> = typed(spec("inference/proposal", 4, 1));
/// Transitions (controller → learner).
pub const TRANSITION: Topic<Transition> = typed(spec("learner/transition", 64, 2));
/// Learner acknowledgements (learner → controller).
pub const TRANSITION_ACK: Topic<TransitionAck> = typed(spec("learner/ack", 16, 1));
/// Sim-only scene control.
pub const SIM_REQUEST: Topic<SimControlRequest> = typed(sim_only(spec("sim/request", 8, 4)));
pub const SIM_RESPONSE: Topic<SimControlResponse> = typed(sim_only(spec("sim/response", 8, 1)));
/// Heartbeats of every process (processes → supervisor).
pub const HEARTBEAT: Topic<Heartbeat> = typed(TopicSpec {
    max_publishers: 8,
    ..spec("health/heartbeat", 32, 8)
});

/// Every topic of a deployment.
pub const ALL_TOPICS: [TopicSpec; 13] = [
    ROBOT_STATE.spec,
    SERVO_COMMAND.spec,
    ROBOT_REQUEST.spec,
    ROBOT_RESPONSE.spec,
    CAMERA_TRIGGER.spec,
    CAMERA_FRAME.spec,
    HEIGHTMAP.spec,
    PROPOSAL.spec,
    TRANSITION.spec,
    TRANSITION_ACK.spec,
    SIM_REQUEST.spec,
    SIM_RESPONSE.spec,
    HEARTBEAT.spec,
];

/// Full service name of a topic under a deployment prefix.
pub fn service_name(prefix: &str, topic: &TopicSpec) -> String {
    format!("{prefix}/{}", topic.leaf)
}

/// Why a deployment prefix was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "deployment prefix {0:?} is invalid: expected 1-32 characters of a-z, A-Z, 0-9, '-' or '_'"
)]
pub struct PrefixError(pub String);

/// Checks a prefix: it becomes part of file names in /dev/shm.
pub fn validate_prefix(prefix: &str) -> Result<(), PrefixError> {
    let ok = !prefix.is_empty()
        && prefix.len() <= 32
        && prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(PrefixError(prefix.to_string()))
    }
}

/// The iceoryx2 file prefix of a deployment: every shared-memory file it creates starts so.
pub fn file_prefix(prefix: &str) -> String {
    format!("qpick_{prefix}_")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_derive_from_prefix_and_are_unique() {
        let names: std::collections::HashSet<_> =
            ALL_TOPICS.iter().map(|t| service_name("t1", t)).collect();
        assert_eq!(names.len(), ALL_TOPICS.len());
        assert!(names.iter().all(|n| n.starts_with("t1/")));
    }

    #[test]
    fn prefix_validation() {
        assert!(validate_prefix("qpick").is_ok());
        assert!(validate_prefix("test_17-a").is_ok());
        assert!(validate_prefix("").is_err());
        assert!(validate_prefix("a/b").is_err());
        assert!(validate_prefix(&"x".repeat(33)).is_err());
    }
}
