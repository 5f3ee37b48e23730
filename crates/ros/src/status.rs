//! Diagnostics of a process that is not a controller node — e.g. `tandem fri` driving a KUKA
//! LWR4 over FRI — on ROS 2's `/diagnostics` (`diagnostic_msgs/DiagnosticArray`, reliable), so
//! that `rqt_robot_monitor` and the rest of the stack see it live: every [`StatusSource`] is
//! asked at the configured rate and published as one status of the array.

use std::net::IpAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, Publisher};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

use crate::config::NodeConfig;
use crate::msg::{DiagnosticArray, Header, RosType, Time};
use crate::node::NodeError;
use crate::publish::{StatusSource, extra_status};

/// Publishes the sources' statuses until [`StatusPublisher::stop`] (or drop).
pub struct StatusPublisher {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

impl StatusPublisher {
    /// Joins `node.domain_id` (DDS restricted to `node.network`: loopback by default) as
    /// `node.name` and publishes the sources on `topic` at `rate_hz` (0.1–100 Hz).
    pub fn start(
        node: &NodeConfig,
        topic: &str,
        rate_hz: f64,
        mut sources: Vec<Box<dyn StatusSource>>,
    ) -> Result<StatusPublisher, NodeError> {
        if !(0.1..=100.0).contains(&rate_hz) {
            return Err(NodeError::Setup(format!("status rate {rate_hz} Hz outside 0.1–100 Hz")));
        }
        let dds = |what: &'static str| move |e: String| NodeError::Dds(format!("{what}: {e}"));
        let mut builder = DomainParticipantBuilder::new(node.domain_id);
        if let Some(addrs) = node.network.only_addresses() {
            builder = builder.with_only_networks(addrs.into_iter().collect::<Vec<IpAddr>>());
        }
        let participant = builder.build().map_err(|e| dds("participant")(format!("{e:?}")))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| dds("context")(format!("{e:?}")))?;
        let mut ros_node = context
            .new_node(
                NodeName::new(&node.namespace, &node.name)
                    .map_err(|e| dds("node name")(format!("{e:?}")))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| dds("node")(format!("{e:?}")))?;
        let qos = QosProfile::subscription_default()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 })
            .reliability_reliable(WhenFull::Wait(Duration::from_millis(20)));
        let name = Name::parse(topic).map_err(|e| dds("topic")(format!("{e:?}")))?;
        let type_name = MessageTypeName::new(DiagnosticArray::PACKAGE, DiagnosticArray::NAME);
        let t = ros_node
            .create_topic(&name, type_name, &qos)
            .map_err(|e| dds("topic")(format!("{e:?}")))?;
        let publisher: Publisher<DiagnosticArray> =
            ros_node.create_publisher(&t, None).map_err(|e| dds("publisher")(format!("{e:?}")))?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let every = Duration::from_secs_f64(1.0 / rate_hz);
        let thread = std::thread::Builder::new()
            .name("tandem-ros-status".into())
            .spawn(move || {
                // The node and its context live as long as the publisher.
                let (_context, _node) = (context, ros_node);
                let mut published = 0;
                let mut next = Instant::now();
                while !flag.load(Ordering::Relaxed) {
                    let status = sources.iter_mut().map(|s| extra_status(s.status())).collect();
                    let header =
                        Header { stamp: Time::from_seconds(unix_now()), frame_id: String::new() };
                    if publisher.publish(DiagnosticArray { header, status }).is_ok() {
                        published += 1;
                    }
                    next += every;
                    std::thread::sleep(next.saturating_duration_since(Instant::now()));
                }
                published
            })
            .map_err(|e| NodeError::Setup(format!("status thread: {e}")))?;
        Ok(StatusPublisher { stop, thread: Some(thread) })
    }

    /// Stops publishing; the number of arrays published.
    pub fn stop(mut self) -> u64 {
        self.halt()
    }

    fn halt(&mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().map_or(0, |t| t.join().unwrap_or(0))
    }
}

impl Drop for StatusPublisher {
    fn drop(&mut self) {
        self.halt();
    }
}

/// Seconds since the Unix epoch (the clock ROS stamps use).
fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}
