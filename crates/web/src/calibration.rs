//! The headset's reference space → the robot's world frame `W` (docs/interface.md,
//! "Calibration"), and the head sample built from a WebXR viewer pose.
//!
//! WebXR poses are in the `local-floor` reference space (y up, the viewer looks along its −z).
//! A calibration is a rigid transform `p_W = R p_X + t`. The default puts the reference
//! space's origin where the session expects the operator to stand, facing the robot; the
//! documented procedure fits it to three or more point pairs (the controller's tip on the
//! robot's tool tip) with the Kabsch method.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use tandem_control::HeadSample;

/// A rigid transform from the headset's reference space to `W`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// `R` (reference space → `W`).
    pub rotation: Matrix3<f64>,
    /// `t`: the reference space's origin in `W` (m).
    pub translation: Vector3<f64>,
}

/// `R` of a reference space whose −z (forward) is `W`'s −x and whose y (up) is `W`'s z: an
/// operator standing on the robot's +x side, facing it.
pub fn facing_minus_x() -> Matrix3<f64> {
    // Columns: the images of the reference space's x, y, z axes.
    Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
}

/// Why a calibration could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer than three pairs.
    #[error("{0} point pairs; at least 3 are needed")]
    TooFew(usize),
    /// The points are (nearly) on one line: the rotation about it is undetermined.
    #[error("the points are nearly collinear (spread {0:.4} m); touch three poses farther apart")]
    Degenerate(f64),
    /// The pairs do not fit one rigid transform (a touch was off, or the robot moved).
    #[error("the touches do not fit one rigid transform (RMS {0:.4} m); reset and touch again")]
    Inconsistent(f64),
}

/// The largest RMS residual (m) a fit accepts.
pub const MAX_RMS_M: f64 = 0.02;

/// The smallest spread (second singular value of the centred points, m) a fit accepts.
const MIN_SPREAD_M: f64 = 0.05;

impl Calibration {
    /// The default: the reference space's origin at `origin_w` (the operator's floor point),
    /// facing the robot along `W`'s −x.
    pub fn standing_at(origin_w: Vector3<f64>) -> Calibration {
        Calibration { rotation: facing_minus_x(), translation: origin_w }
    }

    /// A point of the reference space in `W`.
    pub fn to_world(&self, p_x: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_x + self.translation
    }

    /// The head sample of a viewer pose (`position`, quaternion `[x, y, z, w]`) measured at
    /// `t` on the controller's clock: `p_s = R p + t`, `R_s = R R_view diag(1, −1, −1)` (the
    /// viewer's −z becomes the line of sight `z_s`, its y becomes down). The quaternion is not
    /// normalised: a bad one gives a matrix that is not a rotation, which the controller's
    /// head filter rejects like any malformed head input.
    pub fn head_sample(&self, t: f64, position: [f64; 3], orientation: [f64; 4]) -> HeadSample {
        let [x, y, z, w] = orientation;
        let r_view =
            UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z)).to_rotation_matrix();
        let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        HeadSample {
            t,
            position: self.to_world(&Vector3::from(position)),
            rotation: self.rotation * r_view.matrix() * flip,
            valid: true,
        }
    }

    /// The least-squares rigid transform mapping `pairs[i].0` (reference space) onto
    /// `pairs[i].1` (`W`) (Kabsch), with its RMS residual (m).
    pub fn fit(
        pairs: &[(Vector3<f64>, Vector3<f64>)],
    ) -> Result<(Calibration, f64), CalibrationError> {
        if pairs.len() < 3 {
            return Err(CalibrationError::TooFew(pairs.len()));
        }
        let n = pairs.len() as f64;
        let cx = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
        let cw = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
        let mut h = Matrix3::zeros();
        let (mut spread_x, mut spread_w) = (Matrix3::zeros(), Matrix3::zeros());
        for (x, w) in pairs {
            h += (x - cx) * (w - cw).transpose();
            spread_x += (x - cx) * (x - cx).transpose();
            spread_w += (w - cw) * (w - cw).transpose();
        }
        // The second largest spread of either point set: near 0 when the points are on a line.
        let second = |m: Matrix3<f64>| {
            let mut ev: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
            ev.sort_by(|a, b| b.total_cmp(a));
            (ev[1].max(0.0) / n).sqrt()
        };
        let spread = second(spread_x).min(second(spread_w));
        if spread < MIN_SPREAD_M {
            return Err(CalibrationError::Degenerate(spread));
        }
        let svd = h.svd(true, true);
        let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
        let v = v_t.transpose();
        let d = (v * u.transpose()).determinant().signum();
        let rotation = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
        let cal = Calibration { rotation, translation: cw - rotation * cx };
        let rms = (pairs.iter().map(|(x, w)| (cal.to_world(x) - w).norm_squared()).sum::<f64>()
            / n)
            .sqrt();
        if rms > MAX_RMS_M {
            return Err(CalibrationError::Inconsistent(rms));
        }
        Ok((cal, rms))
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn default_maps_up_to_z_and_forward_to_minus_x() {
        let cal = Calibration::standing_at(Vector3::new(1.3, 0.0, -0.8));
        assert!((cal.rotation.determinant() - 1.0).abs() < 1e-12);
        // Standing 1.7 m tall at the origin, looking straight ahead (identity orientation).
        let s = cal.head_sample(2.0, [0.0, 1.7, 0.0], [0.0, 0.0, 0.0, 1.0]);
        assert!((s.position - Vector3::new(1.3, 0.0, 0.9)).norm() < 1e-12);
        let z_s = s.rotation.column(2).into_owned();
        assert!((z_s - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12, "{z_s}");
        // The head frame's y is down (camera convention), x is the viewer's right.
        assert!((s.rotation.column(1) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((s.rotation.column(0) - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((s.rotation.determinant() - 1.0).abs() < 1e-12);
        // Turning the head 90° left (about the reference y axis) looks along W's −y.
        let h = std::f64::consts::FRAC_PI_4;
        let s = cal.head_sample(2.0, [0.0, 1.7, 0.0], [0.0, h.sin(), 0.0, h.cos()]);
        assert!((s.rotation.column(2) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn a_non_unit_quaternion_is_not_a_rotation() {
        let cal = Calibration::standing_at(Vector3::zeros());
        let s = cal.head_sample(0.0, [0.0; 3], [0.0, 0.0, 0.0, 2.0]);
        assert!((s.rotation.transpose() * s.rotation - Matrix3::identity()).norm() > 1.0);
    }

    #[test]
    fn fit_refuses_too_few_and_collinear_points() {
        let p = |x: f64| (Vector3::new(x, 0.0, 0.0), Vector3::new(x, 1.0, 0.0));
        assert_eq!(Calibration::fit(&[p(0.0), p(1.0)]), Err(CalibrationError::TooFew(2)));
        assert!(matches!(
            Calibration::fit(&[p(0.0), p(0.5), p(1.0)]),
            Err(CalibrationError::Degenerate(_))
        ));
        // The spread bound (0.05 m), probed on both sides: four touches at (±0.5, 0) and
        // (0, ±b) spread b/√2 across their line.
        let cross = |spread: f64| {
            let b = spread * std::f64::consts::SQRT_2;
            let t = Vector3::new(0.1, 0.2, 0.3);
            [[0.5, 0.0], [-0.5, 0.0], [0.0, b], [0.0, -b]]
                .map(|[x, y]| (Vector3::new(x, y, 0.0), Vector3::new(x, y, 0.0) + t))
        };
        match Calibration::fit(&cross(0.049)) {
            Err(CalibrationError::Degenerate(s)) => assert!((s - 0.049).abs() < 1e-9, "{s}"),
            r => panic!("a spread of 0.049 m: {r:?}"),
        }
        let (cal, rms) = Calibration::fit(&cross(0.051)).unwrap();
        assert!(rms < 1e-9 && (cal.translation - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-9);
        // Three touches of one still tool tip from points 0.5 m apart: the robot's side is
        // degenerate.
        let still = |x: f64, y: f64| (Vector3::new(x, y, 0.0), Vector3::new(0.1, 0.2, 0.3));
        assert!(matches!(
            Calibration::fit(&[still(0.0, 0.0), still(0.5, 0.0), still(0.0, 0.5)]),
            Err(CalibrationError::Degenerate(_))
        ));
        // A mirrored set fits no rotation.
        let mirror = |x: f64, y: f64, z: f64| (Vector3::new(x, y, z), Vector3::new(-x, y, z));
        let pairs = [
            mirror(0.0, 0.0, 0.0),
            mirror(0.5, 0.0, 0.0),
            mirror(0.0, 0.5, 0.0),
            mirror(0.0, 0.0, 0.5),
        ];
        let r = Calibration::fit(&pairs);
        assert!(matches!(r, Err(CalibrationError::Inconsistent(_))), "{r:?}");
    }

    proptest! {
        /// The fit recovers a random rigid transform from three to six random touches, with
        /// millimetre noise giving a millimetre-level residual.
        #[test]
        fn fit_recovers_a_random_rigid_transform(
            axis_angle in prop::array::uniform3(-3.0f64..3.0),
            t in prop::array::uniform3(-2.0f64..2.0),
            pts in prop::collection::vec(prop::array::uniform3(-0.6f64..0.6), 3..7),
            noise in prop::collection::vec(prop::array::uniform3(-1e-3f64..1e-3), 7),
        ) {
            let truth = Calibration {
                rotation: *Rotation3::new(Vector3::from(axis_angle)).matrix(),
                translation: Vector3::from(t),
            };
            let pairs: Vec<_> = pts
                .iter()
                .zip(&noise)
                .map(|(p, e)| {
                    let x = Vector3::from(*p);
                    (x, truth.to_world(&x) + Vector3::from(*e))
                })
                .collect();
            // The spread as documented (the second singular value of the centred reference
            // points, / √n), computed here by an SVD of the points themselves. The robot's
            // side differs from it by the noise only: by at most √3 mm.
            let n = pairs.len();
            let c = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n as f64;
            let centred = nalgebra::DMatrix::from_fn(n, 3, |i, j| pairs[i].0[j] - c[j]);
            let mut sv: Vec<f64> = centred.svd(false, false).singular_values.iter().copied().collect();
            sv.sort_by(|a, b| b.total_cmp(a));
            let spread = sv[1] / (n as f64).sqrt();
            let slack = 2e-3;
            match Calibration::fit(&pairs) {
                Ok((cal, rms)) => {
                    prop_assert!(spread > 0.05 - slack, "fitted a spread of {spread}");
                    prop_assert!(rms < 2e-3, "rms {rms}");
                    prop_assert!((cal.rotation.determinant() - 1.0).abs() < 1e-9);
                    for (x, w) in &pairs {
                        prop_assert!((cal.to_world(x) - w).norm() < 4e-3);
                    }
                }
                Err(CalibrationError::Degenerate(s)) => {
                    // Refused only when the points really are nearly on a line (0.05 m, the
                    // documented bound), and the spread reported is theirs.
                    prop_assert!(spread < 0.05 + slack, "refused a spread of {spread} ({s})");
                    prop_assert!((s - spread).abs() < slack, "reported {s}, the points' {spread}");
                }
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }
}
