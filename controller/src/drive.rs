//! What the controller does once ready: training iterations up to the configured total, or an
//! evaluation over scene files, carrying on when the robot went away and came back.

use std::time::Duration;

use ipc_types::config::{Config, ControllerMode};

use crate::episode::{Environment, Episode, EpisodeStats};
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};

/// How long the servo loop waits for a state once the robot runs.
const STATE_TIMEOUT: Duration = Duration::from_secs(3);

/// Syncs with the robot, then runs the episode (or the evaluation) to its end.
pub fn drive<L: RobotLink, E: Environment>(
    config: &Config,
    episode: &mut Episode,
    arm: &mut Arm<L>,
    env: &mut E,
) -> Result<EpisodeStats, ServoError> {
    // The robot may still be starting: wait for its first state as long as a process may
    // take to become ready, then hold the servo loop to a short timeout.
    let starting = Duration::from_secs_f64(config.supervisor.ready_timeout_s);
    arm.servo.set_state_timeout(starting);
    let first = arm.servo.sync();
    arm.servo.set_state_timeout(STATE_TIMEOUT);
    first?;
    let scenes =
        config.controller.mode == ControllerMode::Eval && !config.controller.eval_scenes.is_empty();
    let limit = config.controller.iterations;
    loop {
        let r = if scenes {
            crate::eval::run_eval(episode, arm, env).map(|r| {
                tracing::info!(runs = r.len(), "evaluation finished");
                episode.stats.clone()
            })
        } else {
            // With a transitions log, `iterations` is the log's total: a restarted controller
            // (its iteration read from the log) stops where the first one would have.
            let done = if episode.log_path.is_some() {
                episode.iteration
            } else {
                episode.stats.transitions
            };
            let left = limit.saturating_sub(done);
            if limit > 0 && left == 0 {
                return Ok(episode.stats.clone());
            }
            episode.run_until(arm, env, left)
        };
        match r {
            // The robot went away mid-motion (e.g. sim-server restarting): wait for its first
            // fresh state as long as a process may take to start, then carry on from there.
            Err(ServoError::RobotSilent(d)) => {
                tracing::warn!("robot silent for {d:?}: waiting for it to come back");
                arm.servo.forget_commanded();
                arm.servo.set_state_timeout(starting);
                let back = arm.servo.resync();
                arm.servo.set_state_timeout(STATE_TIMEOUT);
                back?;
            }
            other => return other,
        }
    }
}
