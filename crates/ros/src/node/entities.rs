//! The node's DDS entities: QoS profiles from the configuration, topics, subscriptions and
//! publishers.

use std::time::Duration;

use ros2_client::dds::{Node, Publisher, Subscription};
use ros2_client::qos::{Durability, History, Reliability as QosReliability, WhenFull};
use ros2_client::{MessageTypeName, Name, QosProfile};

use super::{NodeError, dds};
use crate::config::Reliability;
use crate::msg::RosType;

/// The QoS of a class of topics (`[qos]` of the configuration).
pub(super) fn qos(r: Reliability, depth: usize) -> QosProfile {
    let base = QosProfile::subscription_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth });
    match r {
        Reliability::BestEffort => base.reliability(QosReliability::BestEffort),
        Reliability::Reliable => {
            base.reliability_reliable(WhenFull::Wait(Duration::from_millis(20)))
        }
    }
}

/// Makes the node's topics and endpoints.
pub(super) struct Endpoints<'a> {
    pub(super) node: &'a mut Node,
}

impl Endpoints<'_> {
    fn topic<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
        let n = Name::parse(name).map_err(dds(name))?;
        self.node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), q).map_err(dds(name))
    }

    pub(super) fn subscribe<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<Subscription<M>, NodeError> {
        let t = self.topic::<M>(name, q)?;
        self.node.create_subscription(&t, None).map_err(dds(name))
    }

    pub(super) fn publisher<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<Option<Publisher<M>>, NodeError> {
        if name.is_empty() {
            return Ok(None);
        }
        let t = self.topic::<M>(name, q)?;
        self.node.create_publisher(&t, None).map(Some).map_err(dds(name))
    }
}
