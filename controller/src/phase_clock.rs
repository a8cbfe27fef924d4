//! Robot time per phase of a primitive (approach, descent, close, lift, carry, release), for
//! the cycle-time profile: kept in each transition (`phases_s`, whose medians
//! `qpick cycle-time` prints) and logged at debug level under the `qpick::phases` target.

/// Laps of the arm's motion clock (`Arm::motion_time_s`) since the primitive started.
#[derive(Debug, Clone, Default)]
pub struct PhaseClock {
    last_s: f64,
    laps: Vec<(&'static str, f64)>,
}

impl PhaseClock {
    pub fn start(motion_time_s: f64) -> Self {
        Self {
            last_s: motion_time_s,
            laps: Vec::new(),
        }
    }

    /// Ends the phase `name` at the arm's motion clock `motion_time_s`.
    pub fn lap(&mut self, name: &'static str, motion_time_s: f64) {
        self.laps.push((name, motion_time_s - self.last_s));
        self.last_s = motion_time_s;
    }

    /// The phases so far, in order, with their robot time (s).
    pub fn laps(&self) -> &[(&'static str, f64)] {
        &self.laps
    }

    /// Logs the laps as one line (`primitive` names what they were phases of) and appends
    /// them to `into`.
    pub fn finish(self, primitive: &'static str, into: &mut Vec<(&'static str, f64)>) {
        if tracing::enabled!(target: "qpick::phases", tracing::Level::DEBUG) {
            let laps: Vec<String> = self
                .laps
                .iter()
                .map(|(name, s)| format!("{name}={s:.3}"))
                .collect();
            tracing::debug!(target: "qpick::phases", primitive, laps = %laps.join(" "), "robot time per phase (s)");
        }
        into.extend(self.laps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laps_are_the_differences_of_the_motion_clock() {
        let mut clock = PhaseClock::start(10.0);
        clock.lap("approach", 11.5);
        clock.lap("descent", 11.5);
        clock.lap("close", 12.25);
        let laps = clock.laps();
        assert_eq!(laps.len(), 3);
        assert_eq!(laps[0], ("approach", 1.5));
        assert_eq!(laps[1], ("descent", 0.0));
        assert_eq!(laps[2], ("close", 0.75));
        let mut kept = vec![("release", 0.25)];
        clock.finish("grasp", &mut kept);
        assert_eq!(kept.len(), 4);
        assert_eq!(kept[3], ("close", 0.75));
    }
}
