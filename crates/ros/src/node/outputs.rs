//! The output thread: the joint commands of every cycle, and at `publish.status_rate` the
//! diagnostics, target, clearances and markers (with the FRI link: `/joint_states` too).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use ros2_client::dds::Publisher;
use tandem_control::handover::Reader;
use tandem_control::runtime::RuntimeStats;
use tandem_control::{Diagnostics, StepOutput};
use tandem_model::{KinematicsData, RobotModel};

use super::{POLL_TIMEOUT, Shared};
use crate::convert::JointSample;
use crate::msg::{
    DiagnosticArray, Float64MultiArray, Header, JointState, JointTrajectory, MarkerArray,
    PointStamped,
};
use crate::publish::{self, StatusSource};

/// The output thread's period for `/joint_states` with the robot on an FRI link (100 Hz).
const LINK_JOINT_STATES: Duration = Duration::from_millis(10);

/// The node's publishers (an empty topic name: none).
pub(super) struct Outputs {
    pub(super) position: Option<Publisher<Float64MultiArray>>,
    pub(super) trajectory: Option<Publisher<JointTrajectory>>,
    pub(super) diagnostics: Option<Publisher<DiagnosticArray>>,
    pub(super) target: Option<Publisher<PointStamped>>,
    pub(super) clearances: Option<Publisher<Float64MultiArray>>,
    pub(super) markers: Option<Publisher<MarkerArray>>,
}

/// The output thread's publishers, hand-overs and what it publishes with.
pub(super) struct OutputThread {
    /// With the robot on an FRI link: `/joint_states` of every cycle it read (at most every
    /// [`LINK_JOINT_STATES`]).
    pub(super) link_joints: Option<(Option<Publisher<JointState>>, Reader<JointSample>)>,
    pub(super) shared: Arc<Shared>,
    pub(super) outputs: Outputs,
    pub(super) commands: Receiver<StepOutput>,
    pub(super) diagnostics: Reader<Diagnostics>,
    pub(super) stats: Arc<RuntimeStats>,
    pub(super) status_period: Duration,
    pub(super) joint_names: Vec<String>,
    pub(super) control_points: Vec<String>,
    pub(super) time_from_start: f64,
    pub(super) model: RobotModel,
    pub(super) kin: KinematicsData,
    pub(super) extra: Vec<Box<dyn StatusSource>>,
}

fn send<M: serde::Serialize>(p: &Option<Publisher<M>>, m: impl FnOnce() -> M) {
    if let Some(p) = p
        && let Err(e) = p.publish(m())
    {
        tracing::warn!("tandem ros: publishing failed: {e}");
    }
}

impl OutputThread {
    pub(super) fn run(mut self) {
        let s = self.shared.clone();
        let mut next_status = Instant::now();
        while !s.stop.load(Ordering::Relaxed) {
            let poll = if self.link_joints.is_some() { LINK_JOINT_STATES } else { POLL_TIMEOUT };
            let wait = next_status.saturating_duration_since(Instant::now()).min(poll);
            match self.commands.recv_timeout(wait) {
                Ok(first) => self.publish_commands(Some(first)),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if let Some((publisher, joints)) = &mut self.link_joints {
                let (j, fresh) = joints.latest();
                if fresh && j.t.is_finite() {
                    let n = self.joint_names.len();
                    send(publisher, || JointState {
                        header: Header { stamp: s.clock.to_ros(j.t), frame_id: String::new() },
                        name: self.joint_names.clone(),
                        position: j.q[..n].to_vec(),
                        velocity: j.qd[..n].to_vec(),
                        effort: Vec::new(),
                    });
                }
            }
            let now = Instant::now();
            if now >= next_status {
                // Re-phase after a slow publication rather than publishing back to back.
                next_status = (next_status + self.status_period).max(now);
                self.publish_status();
            }
        }
        // The node stops its control loop before this thread (`RosNode::stop`): what it handed
        // over is published, and a last status counts every command, so that the last
        // `commands` on `/diagnostics` is what went out.
        self.publish_commands(None);
        self.publish_status();
    }

    /// `first`, then every command waiting in the hand-over, in order: the guard's bounds hold
    /// between consecutive commands, so none may be skipped (a backlog goes out back to back).
    fn publish_commands(&mut self, first: Option<StepOutput>) {
        let mut next = first.or_else(|| self.commands.try_recv().ok());
        while let Some(out) = next {
            send(&self.outputs.position, || publish::position_command(&out));
            send(&self.outputs.trajectory, || {
                publish::trajectory_command(&out, &self.joint_names, self.time_from_start)
            });
            next = self.commands.try_recv().ok();
        }
    }

    fn publish_status(&mut self) {
        let d = *self.diagnostics.latest().0;
        let s = &self.shared;
        let header = Header { stamp: s.clock.to_ros(d.t), frame_id: s.world.clone() };
        let inputs = s.inputs.snapshot();
        let last = s.inputs.last_rejection();
        send(&self.outputs.diagnostics, || {
            publish::diagnostic_array(
                header.clone(),
                &d,
                &self.control_points,
                &inputs,
                &last,
                &self.stats,
                &mut self.extra,
            )
        });
        send(&self.outputs.target, || publish::target(&d, header.clone()));
        send(&self.outputs.clearances, || publish::clearances(&d));
        send(&self.outputs.markers, || publish::markers(&header, &d, &self.model, &mut self.kin));
    }
}
