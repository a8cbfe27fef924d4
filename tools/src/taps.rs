//! A passive observer's subscriptions (the profiler, the viewer): every pipeline topic, read
//! beside the processes without taking anything from them (pub-sub gives each subscriber its
//! own copy).

use anyhow::Result;
use iceoryx2::waitset::{WaitSet, WaitSetGuard};
use ipc_types::messages::{
    FrameHeader, HeightmapHeader, ProposalHeader, RobotState, ServoCommand, SimControlResponse,
    Transition,
};
use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Receive, SliceInbox, Svc};

pub struct Taps {
    pub frames: SliceInbox<FrameHeader>,
    pub heightmaps: SliceInbox<HeightmapHeader>,
    pub proposals: SliceInbox<ProposalHeader>,
    pub transitions: Inbox<Transition>,
    pub states: Inbox<RobotState>,
    pub commands: Inbox<ServoCommand>,
    pub sim: Inbox<SimControlResponse>,
}

impl Taps {
    pub fn open(bus: &Bus) -> Result<Self> {
        Ok(Self {
            frames: bus.slice_inbox(&services::CAMERA_FRAME)?,
            heightmaps: bus.slice_inbox(&services::HEIGHTMAP)?,
            proposals: bus.slice_inbox(&services::PROPOSAL)?,
            transitions: bus.inbox(&services::TRANSITION)?,
            states: bus.inbox(&services::ROBOT_STATE)?,
            commands: bus.inbox(&services::SERVO_COMMAND)?,
            sim: bus.inbox(&services::SIM_RESPONSE)?,
        })
    }

    /// Wakes `waitset` whenever any tapped topic has news; keep the guards while waiting.
    pub fn attach<'w>(
        &'w self,
        waitset: &'w WaitSet<Svc>,
    ) -> Result<Vec<WaitSetGuard<'w, 'w, Svc>>> {
        let listeners = [
            self.frames.listener(),
            self.heightmaps.listener(),
            self.proposals.listener(),
            self.transitions.listener(),
            self.states.listener(),
            self.commands.listener(),
            self.sim.listener(),
        ];
        let guards = listeners
            .into_iter()
            .map(|l| waitset.attach_notification(l));
        Ok(guards.collect::<Result<Vec<_>, _>>()?)
    }
}
