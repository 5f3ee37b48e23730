//! The random acceleration-level problem sets shared by the SNS benchmark and the
//! `solve_times` example (the example includes this file with `#[path]`).

use nalgebra::SMatrix;
use tandem_sns::{FixedProblem, JointBounds, acceleration_box};

struct Rng(u64);
impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn sym(&mut self, a: f64) -> f64 {
        a * (2.0 * self.unit() - 1.0)
    }
}

/// `count` random `M × 7` acceleration-level problems with boxes shaped from LWR4-like limits
/// at random states; with `secondary`, a configuration-space objective as well.
pub fn problems<const M: usize>(count: usize, secondary: bool) -> Vec<FixedProblem> {
    let mut rng = Rng(42);
    let deg = std::f64::consts::PI / 180.0;
    let lim = JointBounds {
        q_min: -120.0 * deg,
        q_max: 120.0 * deg,
        v_max: 110.0 * deg,
        a_max: 300.0 * deg,
    };
    (0..count)
        .map(|_| {
            let mut p = FixedProblem::new(7).unwrap();
            let (mut lo, mut hi, mut br) = ([0.0; 7], [0.0; 7], [0.0; 7]);
            let mut qd = [0.0; 7];
            for i in 0..7 {
                let q = rng.sym(118.0 * deg);
                qd[i] = rng.sym(lim.v_max);
                let b = acceleration_box(&lim, q, qd[i], 0.005, (f64::NEG_INFINITY, f64::INFINITY));
                (lo[i], hi[i], br[i]) = (b.lower, b.upper, b.brake);
            }
            p.set_box(&lo, &hi, Some(&br)).unwrap();
            let j = SMatrix::<f64, M, 7>::from_fn(|_, _| rng.sym(1.0));
            let dx: Vec<f64> = (0..M).map(|_| rng.sym(8.0)).collect();
            let drift: Vec<f64> = (0..M).map(|_| rng.sym(0.5)).collect();
            p.push_task(&j, &dx, &drift).unwrap();
            if secondary {
                let z: Vec<f64> = qd.iter().map(|v| -4.0 * v + rng.sym(1.0)).collect();
                p.push_joint_task(&z).unwrap();
            }
            p
        })
        .collect()
}
