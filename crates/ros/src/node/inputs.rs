//! The input thread: head pose, joint states, mode and `θ_d` from their topics, checked and
//! converted, into the control loop's hand-overs (and the joint states into the depth
//! thread's history); the counters of every input.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::SyncSender;

use ros2_client::dds::Subscription;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use tandem_control::handover::Writer;
use tandem_control::runtime::OperatorCommand;

use super::{POLL_TIMEOUT, Shared};
use crate::convert::{self, JointMap, JointSample, JointStateFilter, Rejection};
use crate::msg::{Float64, JointState, PoseStamped, RosType, StringMsg};
use crate::publish::InputCount;

/// The inputs the node counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// Head poses.
    Head,
    /// Joint states (as the robot port takes them).
    JointStates,
    /// Depth images.
    Depth,
    /// Camera infos.
    CameraInfo,
    /// Mode commands.
    Mode,
    /// `θ_d` commands.
    ThetaD,
}

impl Input {
    const ALL: [Input; 6] = [
        Input::Head,
        Input::JointStates,
        Input::Depth,
        Input::CameraInfo,
        Input::Mode,
        Input::ThetaD,
    ];

    /// The name in diagnostics.
    pub fn name(self) -> &'static str {
        match self {
            Input::Head => "head",
            Input::JointStates => "joint_states",
            Input::Depth => "depth",
            Input::CameraInfo => "camera_info",
            Input::Mode => "mode",
            Input::ThetaD => "theta_d",
        }
    }
}

/// Received and rejected counters of every input, and the last rejection.
#[derive(Debug, Default)]
pub struct InputStats {
    counts: [(AtomicU64, AtomicU64); 6],
    last: Mutex<String>,
}

impl InputStats {
    pub(super) fn received(&self, i: Input) {
        self.counts[i as usize].0.fetch_add(1, Ordering::Relaxed);
    }

    pub(super) fn rejected(&self, i: Input, why: &Rejection) {
        let n = self.counts[i as usize].1.fetch_add(1, Ordering::Relaxed) + 1;
        let text = format!("{}: {why}", i.name());
        // Log the first rejections of each input, then every 100th.
        if n <= 10 || n.is_multiple_of(100) {
            tracing::warn!("tandem ros: rejected {text} ({n} so far)");
        }
        *self.last.lock().unwrap_or_else(|p| p.into_inner()) = text;
    }

    /// The counters of every input.
    pub fn snapshot(&self) -> Vec<(&'static str, InputCount)> {
        Input::ALL
            .iter()
            .map(|&i| {
                let (r, j) = &self.counts[i as usize];
                (
                    i.name(),
                    InputCount {
                        received: r.load(Ordering::Relaxed),
                        rejected: j.load(Ordering::Relaxed),
                    },
                )
            })
            .collect()
    }

    /// The last rejection (`input: reason`), empty if none.
    pub fn last_rejection(&self) -> String {
        self.last.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

/// Takes every queued message of `sub`, handing each to `f`.
/// A sample that does not deserialize is rejected (counted under `input` when given); the
/// rest of the queue is taken at the next wake-up.
pub(super) fn drain<M: RosType>(
    sub: &Subscription<M>,
    stats: &InputStats,
    input: Option<Input>,
    mut f: impl FnMut(M),
) {
    loop {
        match sub.take() {
            Ok(Some((m, _))) => f(m),
            Ok(None) => break,
            Err(e) => {
                if let Some(i) = input {
                    stats.received(i);
                    stats.rejected(i, &Rejection::Undecodable(format!("{e:?}")));
                }
                break;
            }
        }
    }
}

/// The input thread's subscriptions and hand-overs.
pub(super) struct InputThread {
    pub(super) shared: Arc<Shared>,
    pub(super) head_sub: Subscription<PoseStamped>,
    pub(super) joint_sub: Subscription<JointState>,
    pub(super) mode_sub: Option<Subscription<StringMsg>>,
    pub(super) theta_sub: Option<Subscription<Float64>>,
    pub(super) head: Writer<Option<tandem_control::HeadSample>>,
    /// The robot port's joint states (none with the robot on an FRI link).
    pub(super) state: Option<Writer<JointSample>>,
    /// The depth thread's joint history (none without cameras, or with the FRI link's).
    pub(super) history: Option<SyncSender<JointSample>>,
    pub(super) command: Writer<OperatorCommand>,
    pub(super) map: JointMap,
    pub(super) operator: OperatorCommand,
}

impl InputThread {
    pub(super) fn run(self) {
        let InputThread {
            shared: s,
            mut head_sub,
            mut joint_sub,
            mut mode_sub,
            mut theta_sub,
            mut head,
            mut state,
            history,
            mut command,
            map,
            mut operator,
        } = self;
        let Ok(mut poll) = Poll::new() else { return };
        let reg = poll.registry();
        let ok = reg.register(&mut head_sub, Token(0), Interest::READABLE).is_ok()
            && reg.register(&mut joint_sub, Token(1), Interest::READABLE).is_ok()
            && mode_sub
                .as_mut()
                .is_none_or(|s| reg.register(s, Token(2), Interest::READABLE).is_ok())
            && theta_sub
                .as_mut()
                .is_none_or(|s| reg.register(s, Token(3), Interest::READABLE).is_ok());
        if !ok {
            tracing::error!("tandem ros: cannot poll the input subscriptions");
            return;
        }
        let mut events = Events::with_capacity(16);
        let mut filter = JointStateFilter::new(map);
        while !s.stop.load(Ordering::Relaxed) {
            if poll.poll(&mut events, Some(POLL_TIMEOUT)).is_err() {
                continue;
            }
            drain(&head_sub, &s.inputs, Some(Input::Head), |m| {
                s.inputs.received(Input::Head);
                match convert::head_sample(&m, &s.world, &s.clock) {
                    Ok(h) => head.publish(Some(h)),
                    Err(e) => s.inputs.rejected(Input::Head, &e),
                }
            });
            drain(&joint_sub, &s.inputs, Some(Input::JointStates), |m| {
                s.inputs.received(Input::JointStates);
                match filter.accept(&m, &s.clock, s.now()) {
                    Ok(j) => {
                        if let Some(state) = &mut state {
                            state.publish(j);
                        }
                        if let Some(h) = &history {
                            // Full: the depth thread is a whole history behind; drop.
                            let _ = h.try_send(j);
                        }
                    }
                    Err(e) => s.inputs.rejected(Input::JointStates, &e),
                }
            });
            if let Some(sub) = &mode_sub {
                drain(sub, &s.inputs, Some(Input::Mode), |m| {
                    s.inputs.received(Input::Mode);
                    match convert::mode(&m.data) {
                        Ok(mode) => {
                            operator.seq += 1;
                            operator.mode = mode;
                            command.publish(operator);
                        }
                        Err(e) => s.inputs.rejected(Input::Mode, &e),
                    }
                });
            }
            if let Some(sub) = &theta_sub {
                drain(sub, &s.inputs, Some(Input::ThetaD), |m| {
                    s.inputs.received(Input::ThetaD);
                    match convert::theta_d(m.data) {
                        Ok(deg) => {
                            operator.seq += 1;
                            operator.theta_d_deg = deg;
                            command.publish(operator);
                        }
                        Err(e) => s.inputs.rejected(Input::ThetaD, &e),
                    }
                });
            }
        }
    }
}
