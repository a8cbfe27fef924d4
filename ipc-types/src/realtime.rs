//! Real-time scheduling of the calling thread, as ros2_control's servo thread asks for it:
//! `SCHED_FIFO` priority, CPU affinity, locked memory. Each request the OS refuses (no
//! CAP_SYS_NICE or CAP_IPC_LOCK, a CPU this machine lacks) is a warning, not an error: the
//! loop then runs with normal scheduling, as it would on a developer's laptop.

use crate::config::ThreadSchedule;

/// What was asked and what the OS granted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Granted {
    pub priority: Option<u32>,
    pub cpus: Option<Vec<usize>>,
    pub memory_locked: bool,
    /// One line per refused request, naming it and the OS's reason.
    pub refused: Vec<String>,
}

/// Applies `schedule` to the calling thread (`mlockall` to the whole process) and logs what
/// was granted and refused; `who` names the loop in the log.
pub fn apply(schedule: &ThreadSchedule, who: &str) -> Granted {
    let mut granted = Granted::default();
    if schedule.is_default() {
        return granted;
    }
    if !schedule.cpus.is_empty() {
        match set_affinity(&schedule.cpus) {
            Ok(()) => granted.cpus = Some(schedule.cpus.clone()),
            Err(e) => granted
                .refused
                .push(format!("cpus {:?}: {e}", schedule.cpus)),
        }
    }
    if schedule.lock_memory {
        match lock_memory() {
            Ok(()) => granted.memory_locked = true,
            Err(e) => granted.refused.push(format!("lock_memory: {e}")),
        }
    }
    if schedule.priority > 0 {
        match set_fifo_priority(schedule.priority) {
            Ok(()) => granted.priority = Some(schedule.priority),
            Err(e) => granted
                .refused
                .push(format!("SCHED_FIFO priority {}: {e}", schedule.priority)),
        }
    }
    for r in &granted.refused {
        tracing::warn!(
            loop_ = who,
            "real-time request refused, running without it: {r}"
        );
    }
    tracing::info!(
        loop_ = who,
        priority = ?granted.priority,
        cpus = ?granted.cpus,
        memory_locked = granted.memory_locked,
        "real-time scheduling"
    );
    granted
}

fn set_affinity(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET is bounds-checked by the config
    // (indices below CPU_SETSIZE) and again here.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            if c >= crate::config::MAX_CPUS {
                return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput));
            }
            libc::CPU_SET(c, &mut set);
        }
        // pid 0: the calling thread.
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

fn lock_memory() -> std::io::Result<()> {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

fn set_fifo_priority(priority: u32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: param outlives the call; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The calling thread's scheduling policy and priority.
    fn current_policy() -> (i32, i32) {
        // SAFETY: plain queries of the calling thread.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let mut param = libc::sched_param { sched_priority: 0 };
            libc::sched_getparam(0, &mut param);
            (policy, param.sched_priority)
        }
    }

    #[test]
    fn nothing_asked_changes_nothing() {
        let before = current_policy();
        let g = apply(&ThreadSchedule::default(), "test");
        assert_eq!(g, Granted::default());
        assert_eq!(current_policy(), before);
    }

    #[test]
    fn a_cpu_the_machine_lacks_is_refused_with_a_reason_not_an_error() {
        // In its own thread, so that the test runner's threads keep their affinity.
        let g = std::thread::spawn(|| {
            apply(
                &ThreadSchedule {
                    cpus: vec![1023],
                    ..Default::default()
                },
                "test",
            )
        })
        .join()
        .expect("thread");
        assert_eq!(g.cpus, None);
        assert_eq!(g.refused.len(), 1, "{:?}", g.refused);
        assert!(g.refused[0].starts_with("cpus [1023]"), "{:?}", g.refused);
    }

    #[test]
    fn fifo_priority_is_granted_or_refused_and_reported_either_way() {
        let (g, policy) = std::thread::spawn(|| {
            let g = apply(
                &ThreadSchedule {
                    priority: 10,
                    cpus: vec![0],
                    ..Default::default()
                },
                "test",
            );
            (g, current_policy())
        })
        .join()
        .expect("thread");
        assert_eq!(g.cpus, Some(vec![0]));
        match g.priority {
            Some(p) => assert_eq!(policy, (libc::SCHED_FIFO, p as i32)),
            None => {
                assert!(g.refused[0].starts_with("SCHED_FIFO priority 10"), "{g:?}");
                assert_eq!(policy.0, libc::SCHED_OTHER);
            }
        }
    }
}
