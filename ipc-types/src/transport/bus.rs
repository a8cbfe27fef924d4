//! One process's connection to a deployment: its node, and the ports it opens on typed topics.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use super::heartbeat::HeartbeatShared;
use super::ports::{Inbox, Outbox};
use super::slice_ports::{SliceInbox, SliceOutbox};
use super::{alive_nodes, ice, iceoryx_config, remove_deployment_residue, Svc, TransportError};
use crate::services::{self, SliceTopic, Topic, TopicSpec};

type PubSubFactory<P, H> = PortFactory<Svc, P, H>;

/// One process's connection to a deployment: its iceoryx2 node and the prefix.
pub struct Bus {
    node: std::mem::ManuallyDrop<Node<Svc>>,
    prefix: String,
    /// iceoryx2 reports a signal once; remember it.
    terminated: AtomicBool,
    /// The heartbeat, once started: asking whether to stop is a main loop's liveness point.
    pub(super) liveness: std::sync::OnceLock<Arc<HeartbeatShared>>,
}

impl Drop for Bus {
    fn drop(&mut self) {
        // SAFETY: the node is never used again after this point.
        unsafe { std::mem::ManuallyDrop::drop(&mut self.node) };
        // The last process of a deployment to leave removes what iceoryx2 keeps per domain.
        if let Ok(alive) = alive_nodes(&self.prefix) {
            if alive.is_empty() {
                let _ = remove_deployment_residue(&self.prefix);
            }
        }
    }
}

impl Bus {
    /// Creates this process's node on the deployment `prefix`. SIGINT/SIGTERM are caught by
    /// iceoryx2 and surface as [`Bus::termination_requested`] and WaitSet results.
    pub fn open(prefix: &str, node_name: &str) -> Result<Bus, TransportError> {
        let config = iceoryx_config(prefix)?;
        let name = NodeName::new(node_name).map_err(|e| ice("node name", node_name, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<Svc>()
            .map_err(|e| ice("node create", node_name, e))?;
        Ok(Bus {
            node: std::mem::ManuallyDrop::new(node),
            prefix: prefix.to_string(),
            terminated: AtomicBool::new(false),
            liveness: std::sync::OnceLock::new(),
        })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// True once SIGINT or SIGTERM arrived.
    /// Every wait slice of a main loop asks this, so it also counts as the loop's progress
    /// for [`HeartbeatHandle::watch_main_loop`].
    pub fn termination_requested(&self) -> bool {
        if let Some(shared) = self.liveness.get() {
            shared.progress();
        }
        if self.node.wait(Duration::ZERO).is_err() {
            self.terminated.store(true, Ordering::Relaxed);
        }
        self.terminated.load(Ordering::Relaxed)
    }

    /// Removes the resources of dead nodes of this deployment (after a SIGKILL).
    pub fn cleanup_dead_nodes(&self) {
        let state = self.node.try_cleanup_dead_nodes();
        tracing::debug!(?state, "cleaned up dead iceoryx2 nodes");
    }

    fn service_name(&self, topic: &TopicSpec) -> Result<(String, ServiceName), TransportError> {
        let full = services::service_name(&self.prefix, topic);
        let name = ServiceName::new(&full).map_err(|e| ice("service name", &full, e))?;
        Ok((full, name))
    }

    fn event(
        &self,
        full: &str,
        name: &ServiceName,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
        self.node
            .service_builder(name)
            .event()
            .max_notifiers(16)
            .max_listeners(16)
            .open_or_create()
            .map_err(|e| ice("event open", full, e))
    }

    /// The wake-up side of a sender: every pub-sub topic has an event service of its name.
    fn notifier(&self, full: &str, name: &ServiceName) -> Result<Notifier<Svc>, TransportError> {
        let event = self.event(full, name)?;
        let notifier = event.notifier_builder().create();
        notifier.map_err(|e| ice("notifier create", full, e))
    }

    /// What a receiver blocks on (a WaitSet attaches it).
    fn listener(&self, full: &str, name: &ServiceName) -> Result<Listener<Svc>, TransportError> {
        let event = self.event(full, name)?;
        let listener = event.listener_builder().create();
        listener.map_err(|e| ice("listener create", full, e))
    }

    /// The pub-sub service of a fixed-size message topic, with the QoS every process agrees on.
    fn message_service<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: &TopicSpec,
        full: &str,
        name: &ServiceName,
    ) -> Result<PubSubFactory<T, ()>, TransportError> {
        let builder = self.node.service_builder(name).publish_subscribe::<T>();
        builder
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .open_or_create()
            .map_err(|e| ice("pub-sub open", full, e))
    }

    /// The pub-sub service of a byte-payload topic: 8-byte aligned payloads behind header `H`.
    fn slice_service<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &TopicSpec,
        full: &str,
        name: &ServiceName,
    ) -> Result<PubSubFactory<[u8], H>, TransportError> {
        let alignment =
            Alignment::new(8).ok_or_else(|| ice("alignment", full, "8 is not a power of two"))?;
        let builder = self.node.service_builder(name).publish_subscribe::<[u8]>();
        builder
            .user_header::<H>()
            .payload_alignment(alignment)
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .open_or_create()
            .map_err(|e| ice("pub-sub open", full, e))
    }

    /// A publisher of fixed-size messages on `topic`.
    pub fn outbox<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<T>,
    ) -> Result<Outbox<T>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.message_service::<T>(topic, &full, &name)?;
        let publisher = service.publisher_builder().create();
        let publisher = publisher.map_err(|e| ice("publisher create", &full, e))?;
        Ok(Outbox {
            publisher,
            notifier: self.notifier(&full, &name)?,
            service: full,
        })
    }

    /// A subscriber of fixed-size messages on `topic`.
    pub fn inbox<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<T>,
    ) -> Result<Inbox<T>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.message_service::<T>(topic, &full, &name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(topic.buffer)
            .create();
        let subscriber = subscriber.map_err(|e| ice("subscriber create", &full, e))?;
        Ok(Inbox {
            subscriber,
            listener: self.listener(&full, &name)?,
            service: full,
        })
    }

    /// A publisher of `[u8]` payloads (8-byte aligned) behind a header `H`; its shared memory
    /// grows (by powers of two) when a payload exceeds `initial_max_len`.
    pub fn slice_outbox<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &SliceTopic<H>,
        initial_max_len: usize,
    ) -> Result<SliceOutbox<H>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.slice_service::<H>(topic, &full, &name)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(initial_max_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create();
        let publisher = publisher.map_err(|e| ice("publisher create", &full, e))?;
        Ok(SliceOutbox {
            publisher,
            notifier: self.notifier(&full, &name)?,
            service: full,
        })
    }

    /// A subscriber of `[u8]` payloads behind a header `H`.
    pub fn slice_inbox<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &SliceTopic<H>,
    ) -> Result<SliceInbox<H>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.slice_service::<H>(topic, &full, &name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(topic.buffer)
            .create();
        let subscriber = subscriber.map_err(|e| ice("subscriber create", &full, e))?;
        Ok(SliceInbox {
            subscriber,
            listener: self.listener(&full, &name)?,
            service: full,
        })
    }

    /// A WaitSet that returns on SIGINT/SIGTERM.
    pub fn waitset(&self) -> Result<WaitSet<Svc>, TransportError> {
        WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(|e| ice("waitset create", &self.prefix, e))
    }
}
