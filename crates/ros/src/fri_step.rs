//! The controller as an FRI link's command source: the paced controller
//! ([`PacedController`], live inputs through the control loop's hand-overs) stepped once per
//! measurement packet, its command handed to the link as plain joint arrays. Used by the node
//! with `[fri]` and by `tandem fri`.

use tandem_control::runtime::PacedController;
use tandem_fri::JOINTS;
use tandem_fri::cycle::{CycleStep, JointTarget};

/// A [`PacedController`] as the link's [`CycleStep`].
pub struct PacedStep(pub PacedController);

impl CycleStep for PacedStep {
    fn follow_cycle(&mut self, cycle: f64) -> bool {
        self.0.follow_cycle(cycle)
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget> {
        self.0.step(q, qd).map(|o| JointTarget {
            q: std::array::from_fn(|j| o.q()[j]),
            qd: std::array::from_fn(|j| o.qd()[j]),
        })
    }
}
