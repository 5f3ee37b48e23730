//! No heap allocation per solve (fixed and generic-size paths) or per box shaping: a counting
//! global allocator around steady-state calls. A test binary of its own so the allocator
//! affects nothing else.

use nalgebra::DMatrix;
use tandem_sns::{
    DynProblem, DynWorkspace, FixedProblem, FixedWorkspace, JointBounds, JointBox, SolverOptions,
    shape_acceleration_box, solve,
};

#[global_allocator]
static ALLOCATOR: tandem_testkit::CountingAllocator = tandem_testkit::CountingAllocator;

fn jac(seed: f64, m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(m, 7, |r, c| ((seed + 1.7 * r as f64 + 0.9 * c as f64) * 12.9898).sin())
}

#[test]
fn solve_and_box_shaping_do_not_allocate() {
    let opts = SolverOptions::default();
    let lim = [JointBounds { q_min: -2.0, q_max: 2.0, v_max: 2.0, a_max: 5.0 }; 7];
    let mut boxes =
        [JointBox { lower: 0.0, upper: 0.0, brake: 0.0, status: tandem_sns::BoxStatus::Ok }; 7];
    let mut fixed = FixedProblem::new(7).unwrap();
    let mut dynamic = DynProblem::new_dynamic(7, 6, 3).unwrap();
    let mut wf = FixedWorkspace::new(&fixed);
    let mut wd = DynWorkspace::new(&dynamic);
    let jacobians: Vec<DMatrix<f64>> = (0..64).map(|k| jac(k as f64, 1 + k % 6)).collect();
    let (mut lo, mut hi, mut br) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    let before = tandem_testkit::allocations();
    let mut checksum = 0.0;
    for (k, j) in jacobians.iter().enumerate() {
        let m = j.nrows();
        let q: [f64; 7] = std::array::from_fn(|i| (k as f64 * 0.37 + i as f64).sin() * 1.9);
        let qd: [f64; 7] = std::array::from_fn(|i| (k as f64 * 0.71 + i as f64).cos() * 1.5);
        assert!(shape_acceleration_box(&lim, &q, &qd, 0.005, None, &mut boxes));
        for i in 0..7 {
            (lo[i], hi[i], br[i]) = (boxes[i].lower, boxes[i].upper, boxes[i].brake);
        }
        let dx = [3.0, -2.0, 1.0, 0.5, -4.0, 2.5];
        let drift = [0.1, 0.2, -0.1, 0.0, 0.3, -0.2];
        fixed.clear_tasks();
        fixed.set_box(&lo, &hi, Some(&br)).unwrap();
        fixed.push_task(j, &dx[..m], &drift[..m]).unwrap();
        fixed.push_task(&jacobians[(k + 1) % 64].rows(0, 1), &dx[..1], &drift[..1]).unwrap();
        fixed.push_joint_task(&qd).unwrap();
        dynamic.clear_tasks();
        dynamic.set_box(&lo, &hi, Some(&br)).unwrap();
        dynamic.push_task(j, &dx[..m], &drift[..m]).unwrap();
        dynamic.push_joint_task(&qd).unwrap();
        checksum += solve(&opts, &fixed, &mut wf).command()[0];
        checksum += solve(&opts, &dynamic, &mut wd).command()[0];
    }
    let after = tandem_testkit::allocations();
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "{} heap allocations in 128 solves", after - before);
    // The counter does count.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(tandem_testkit::allocations() > after && v.len() == 16);
}
