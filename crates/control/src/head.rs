//! Head input (`docs/equations.md`, notation and I5) and its validity rules (issue "degraded
//! input"): a sample is used only when valid, finite, a proper rotation, not from the future,
//! fresh, and not an outlier (a jump farther than a person can move in the elapsed time). Otherwise
//! the last valid head pose is kept for a grace period, then the controller stops.

use nalgebra::{Matrix3, Vector3};

use crate::params::ControllerParams;

/// One head-tracker sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadSample {
    /// Time the pose was measured (s) (the controller's clock).
    pub t: f64,
    /// Head position `p_s` in `W` (m).
    pub position: Vector3<f64>,
    /// Head orientation `R_s` (head → `W`); its z axis is the line of sight.
    pub rotation: Matrix3<f64>,
    /// The tracker's own validity flag.
    pub valid: bool,
}

/// Why the latest sample was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadRejection {
    /// Flagged invalid by the tracker.
    Invalid,
    /// NaN or infinite numbers, or a matrix that is not a rotation.
    Malformed,
    /// Older than `head_max_age`, or stamped in the future.
    Stale,
    /// A jump farther than `head_max_speed · Δt + head_jump_margin` from the last accepted
    /// sample.
    Outlier,
}

/// The head input's state this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadStatus {
    /// A fresh valid sample is in use.
    Tracking,
    /// No usable sample, the last valid pose is kept (within the grace period).
    Holding,
    /// No usable sample for longer than the grace period (or never): the controller stops.
    Lost,
}

impl HeadRejection {
    /// The reason's name in records (`invalid`, `malformed`, `stale`, `outlier`).
    pub fn as_str(self) -> &'static str {
        match self {
            HeadRejection::Invalid => "invalid",
            HeadRejection::Malformed => "malformed",
            HeadRejection::Stale => "stale",
            HeadRejection::Outlier => "outlier",
        }
    }
}

impl HeadStatus {
    /// The state's name in records (`tracking`, `holding`, `lost`).
    pub fn as_str(self) -> &'static str {
        match self {
            HeadStatus::Tracking => "tracking",
            HeadStatus::Holding => "holding",
            HeadStatus::Lost => "lost",
        }
    }
}

/// The head filter's memory.
#[derive(Debug, Clone, Default)]
pub struct HeadFilter {
    accepted: Option<HeadSample>,
    /// The last sample classified and rejected, so that a sample delivered again is not
    /// counted again. A rejected sample never moves what counts as newest: only the accepted
    /// one does.
    last_rejected: Option<(HeadSample, HeadRejection)>,
    /// Samples rejected as outliers (for diagnostics).
    pub outliers: u64,
    /// Samples rejected for any other reason.
    pub rejected: u64,
}

/// The same delivery of a sample (bitwise: NaN stamps included).
fn same_sample(a: &HeadSample, b: &HeadSample) -> bool {
    a.t.to_bits() == b.t.to_bits()
        && a.valid == b.valid
        && a.position.iter().zip(b.position.iter()).all(|(x, y)| x.to_bits() == y.to_bits())
        && a.rotation.iter().zip(b.rotation.iter()).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn is_rotation(r: &Matrix3<f64>) -> bool {
    r.iter().all(|x| x.is_finite())
        && (r.transpose() * r - Matrix3::identity()).norm() < 1e-6
        && (r.determinant() - 1.0).abs() < 1e-6
}

impl HeadFilter {
    /// The last accepted sample.
    pub fn accepted(&self) -> Option<&HeadSample> {
        self.accepted.as_ref()
    }

    /// Classifies `sample` (the latest the tracker delivered, if any) at time `now` and
    /// returns the status with, when the sample was not used, the reason.
    pub fn update(
        &mut self,
        now: f64,
        sample: Option<&HeadSample>,
        params: &ControllerParams,
    ) -> (HeadStatus, Option<HeadRejection>) {
        let mut rejection = None;
        if let Some(s) = sample {
            // Newer than the sample in use (a non-finite stamp is classified, and rejected).
            let new = self.accepted.is_none_or(|a| s.t > a.t) || !s.t.is_finite();
            if new {
                let seen = self.last_rejected.filter(|(r, _)| same_sample(r, s)).map(|(_, w)| w);
                // A sample flagged invalid or malformed stays so; any other is classified
                // again as time passes (one stamped early becomes valid, counted once).
                let again = matches!(seen, Some(HeadRejection::Invalid | HeadRejection::Malformed));
                let verdict = if again { seen } else { self.classify(now, s, params) };
                match verdict {
                    None => {
                        self.accepted = Some(*s);
                        self.last_rejected = None;
                        return (HeadStatus::Tracking, None);
                    }
                    Some(r) => {
                        if seen.is_none() {
                            if r == HeadRejection::Outlier {
                                self.outliers += 1;
                            } else {
                                self.rejected += 1;
                            }
                        }
                        self.last_rejected = Some((*s, r));
                        rejection = Some(r);
                    }
                }
            } else if now - s.t > params.head_max_age {
                rejection = Some(HeadRejection::Stale);
            } else if self.accepted.is_some_and(|a| a.t == s.t) {
                // The sample in use is still fresh.
                return (HeadStatus::Tracking, None);
            }
        }
        let status = match &self.accepted {
            Some(a) if now - a.t <= params.head_max_age + params.head_grace => HeadStatus::Holding,
            _ => HeadStatus::Lost,
        };
        (status, rejection)
    }

    fn classify(
        &self,
        now: f64,
        s: &HeadSample,
        params: &ControllerParams,
    ) -> Option<HeadRejection> {
        if !s.valid {
            return Some(HeadRejection::Invalid);
        }
        if !(s.t.is_finite()
            && s.position.iter().all(|x| x.is_finite())
            && is_rotation(&s.rotation))
        {
            return Some(HeadRejection::Malformed);
        }
        let age = now - s.t;
        if age > params.head_max_age || age < -params.period {
            return Some(HeadRejection::Stale);
        }
        if let Some(a) = &self.accepted {
            // After the grace period the reference is forgotten: a new pose is re-acquired.
            let lost = now - a.t > params.head_max_age + params.head_grace;
            let reach = params.head_max_speed * (s.t - a.t).max(0.0) + params.head_jump_margin;
            if !lost && (s.position - a.position).norm() > reach {
                return Some(HeadRejection::Outlier);
            }
        }
        None
    }
}
