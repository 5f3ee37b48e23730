//! The node's controller on an FRI link (`[fri]`): stepped once per measurement packet, and the
//! state of every cycle handed to the depth thread (self-removal) and the output thread
//! (`/joint_states`).

use tandem_control::handover::Writer;
use tandem_fri::JOINTS;
use tandem_fri::cycle::{CycleStep, JointTarget};

use crate::convert::JointSample;
use crate::fri_step::PacedStep;

/// The node's controller on an FRI link: the live controller (inputs through the hand-overs)
/// and, for the depth thread's self-removal, the state of every cycle.
pub(super) struct LinkStepper {
    pub(super) live: PacedStep,
    pub(super) joints: Writer<JointSample>,
    /// The same, for the output thread's `/joint_states`.
    pub(super) published: Writer<JointSample>,
}

impl CycleStep for LinkStepper {
    fn follow_cycle(&mut self, cycle: f64) -> bool {
        self.live.follow_cycle(cycle)
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget> {
        let mut sample = JointSample { t: self.live.0.now(), ..JointSample::NONE };
        sample.q[..JOINTS].copy_from_slice(q);
        sample.qd[..JOINTS].copy_from_slice(qd);
        self.joints.publish(sample);
        self.published.publish(sample);
        self.live.step(q, qd)
    }
}
