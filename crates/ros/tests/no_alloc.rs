//! The node's robot port runs inside the control loop: reading the joint state and handing
//! the command over must not touch the heap (a counting global allocator; this test binary
//! holds only this test). Also its staleness rule and that a full channel never blocks.

use tandem_control::StepOutput;
use tandem_control::runtime::RobotPort;
use tandem_ros::RosRobot;
use tandem_ros::convert::JointSample;

#[global_allocator]
static ALLOCATOR: tandem_testkit::CountingAllocator = tandem_testkit::CountingAllocator;

#[test]
fn the_robot_port_neither_allocates_nor_blocks_and_refuses_stale_states() {
    let _serial = tandem_testkit::serial();
    let (mut port, mut state, commands) = RosRobot::new(0.1);
    let (mut q, mut qd) = ([0.0; 7], [0.0; 7]);
    assert!(!port.read_state(0.0, &mut q, &mut qd), "no joint state yet");
    let mut sample = JointSample { t: 1.0, ..JointSample::NONE };
    sample.q[..7].copy_from_slice(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    sample.qd[3] = -1.0;
    state.publish(sample);
    let out = StepOutput { n: 7, ..StepOutput::default() };
    let before = tandem_testkit::counted_thread_allocations();
    tandem_testkit::count_this_thread(true);
    let mut fresh = 0;
    for k in 0..1000 {
        let t = 1.0 + k as f64 * 1e-4;
        fresh += port.read_state(t, &mut q, &mut qd) as usize;
        // Nobody drains the channel: after 4 commands it is full, and sending must not block.
        port.send_command(t, &out);
    }
    tandem_testkit::count_this_thread(false);
    let allocations = tandem_testkit::counted_thread_allocations() - before;
    assert_eq!(allocations, 0, "{allocations} allocations in the port");
    assert_eq!(fresh, 1000);
    assert_eq!(q, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    assert_eq!(qd[3], -1.0);
    assert_eq!(commands.try_iter().count(), 4);
    // Older than 0.1 s, or stamped more than 0.1 s ahead: stale.
    assert!(port.read_state(1.0 + 0.0999, &mut q, &mut qd));
    assert!(!port.read_state(1.0 + 0.1001, &mut q, &mut qd));
    assert!(!port.read_state(1.0 - 0.1001, &mut q, &mut qd));
}
