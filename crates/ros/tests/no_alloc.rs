//! The node's robot port runs inside the control loop: reading the state, guarding the command
//! and handing it over must not touch the heap (a counting global allocator; this test binary
//! holds only this test). Also that a full channel never blocks.

use tandem_control::StepOutput;
use tandem_control::runtime::RobotPort;
use tandem_ros::convert::JointSample;
use tandem_ros::port::{PortLimits, RosRobot};
use tandem_sns::JointBounds;

#[global_allocator]
static ALLOCATOR: tandem_testkit::CountingAllocator = tandem_testkit::CountingAllocator;

#[test]
fn the_robot_port_neither_allocates_nor_blocks() {
    let _serial = tandem_testkit::serial();
    let lim = JointBounds { q_min: -3.0, q_max: 3.0, v_max: 2.0, a_max: 5.0 };
    let limits = PortLimits { max_age: 0.1, max_tracking_error: 0.1 };
    let (mut port, mut state, commands) = RosRobot::new(&[lim; 7], 1e-3, limits).unwrap();
    let (mut q, mut qd) = ([0.0; 7], [0.0; 7]);
    assert!(!port.read_state(0.0, &mut q, &mut qd), "no joint state yet");
    let q0 = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7];
    let mut sample = JointSample { t: 1.0, ..JointSample::NONE };
    sample.q[..7].copy_from_slice(&q0);
    state.publish(sample);
    let before = tandem_testkit::counted_thread_allocations();
    tandem_testkit::count_this_thread(true);
    let mut stepped = 0;
    let mut out = StepOutput { n: 7, ..StepOutput::default() };
    for k in 0..1000 {
        let t = 1.0 + k as f64 * 1e-4;
        let ready = port.read_state(t, &mut q, &mut qd);
        stepped += ready as usize;
        // Holding still, and every 10th cycle a jump the guard brakes.
        out.q[..7].copy_from_slice(&q);
        if k % 10 == 0 {
            out.q[0] += 1.0;
        }
        // Nobody drains the channel: after COMMAND_QUEUE commands it is full, and sending must
        // not block.
        port.send_command(t, ready.then_some(&out));
    }
    tandem_testkit::count_this_thread(false);
    let allocations = tandem_testkit::counted_thread_allocations() - before;
    assert_eq!(allocations, 0, "{allocations} allocations in the port");
    assert_eq!(stepped, 1000);
    assert_eq!(q, q0, "the jumps never left the guard");
    assert_eq!(commands.try_iter().count(), tandem_ros::port::COMMAND_QUEUE);
    let dropped = port.counters().commands_dropped.load(std::sync::atomic::Ordering::Relaxed);
    assert_eq!(dropped, 1000 - tandem_ros::port::COMMAND_QUEUE as u64);
    let c = port.counters();
    assert_eq!(c.guard_interventions.load(std::sync::atomic::Ordering::Relaxed), 100);
}
