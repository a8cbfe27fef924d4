//! Service names and their quality of service. Every name derives from one deployment prefix
//! (`deployment.prefix` in the config), so deployments and tests never share services.

/// A pub-sub topic and the QoS every process opens it with (they must agree).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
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

const fn topic(leaf: &'static str, buffer: usize, max_publishers: usize) -> Topic {
    Topic {
        leaf,
        buffer,
        history: 0,
        max_publishers,
        max_subscribers: 8,
        robot_seam: false,
        sim_only: false,
    }
}

const fn seam(mut t: Topic) -> Topic {
    t.robot_seam = true;
    t
}

const fn sim_only(mut t: Topic) -> Topic {
    t.sim_only = true;
    t
}

/// Robot state at the servo rate (robot → controller, profiler).
pub const ROBOT_STATE: Topic = seam(topic("robot/state", 4, 1));
/// Servo set-points (controller → robot).
pub const SERVO_COMMAND: Topic = seam(topic("robot/command", 4, 2));
/// Robot dashboard requests such as clearing a protective stop.
pub const ROBOT_REQUEST: Topic = seam(topic("robot/request", 4, 4));
pub const ROBOT_RESPONSE: Topic = seam(topic("robot/response", 4, 1));
/// Camera trigger (controller → camera).
pub const CAMERA_TRIGGER: Topic = seam(topic("camera/trigger", 4, 4));
/// RGB-D frames (camera → perception).
pub const CAMERA_FRAME: Topic = seam(topic("camera/frame", 2, 1));
/// Heightmaps (perception → inference, controller).
pub const HEIGHTMAP: Topic = topic("perception/heightmap", 4, 1);
/// Grasp proposals with Q-maps (inference → controller).
pub const PROPOSAL: Topic = topic("inference/proposal", 4, 1);
/// Transitions (controller → learner).
pub const TRANSITION: Topic = topic("learner/transition", 64, 2);
/// Learner acknowledgements (learner → controller).
pub const TRANSITION_ACK: Topic = topic("learner/ack", 16, 1);
/// Sim-only scene control.
pub const SIM_REQUEST: Topic = sim_only(topic("sim/request", 8, 4));
pub const SIM_RESPONSE: Topic = sim_only(topic("sim/response", 8, 1));
/// Heartbeats of every process (processes → supervisor).
pub const HEARTBEAT: Topic = Topic {
    max_publishers: 8,
    ..topic("health/heartbeat", 32, 8)
};

/// Every topic of a deployment.
pub const ALL_TOPICS: [Topic; 13] = [
    ROBOT_STATE,
    SERVO_COMMAND,
    ROBOT_REQUEST,
    ROBOT_RESPONSE,
    CAMERA_TRIGGER,
    CAMERA_FRAME,
    HEIGHTMAP,
    PROPOSAL,
    TRANSITION,
    TRANSITION_ACK,
    SIM_REQUEST,
    SIM_RESPONSE,
    HEARTBEAT,
];

/// Full service name of a topic under a deployment prefix.
pub fn service_name(prefix: &str, topic: &Topic) -> String {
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
