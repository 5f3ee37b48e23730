//! The perception side of the controller: each depth frame is cleaned of the robot at the
//! configuration of the frame's *capture time*, interpolated from the joint history (docs/depth.md,
//! "Self-removal"; docs/controller.md, "Perception"), before the step evaluates distances
//! against it. Allocation-free once built.

use tandem_depth::{
    Camera, Capsule, DepthError, DepthImage, FrameProcessor, ProcessStats, ProcessingParams,
};
use tandem_model::{KinematicsData, MAX_DOF, RobotModel, forward_kinematics};

/// Why a frame could not be cleaned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// The frame's time is outside the joint history (older than kept, or newer than the
    /// latest sample by more than the allowed extrapolation).
    #[error("frame time {t} s is outside the joint history [{from}, {to}] s")]
    OutsideHistory {
        /// The frame's time.
        t: f64,
        /// The oldest sample kept.
        from: f64,
        /// The newest sample.
        to: f64,
    },
    /// The camera index is not one of the pipeline's.
    #[error("no camera {0}")]
    NoCamera(usize),
    /// The depth engine rejected the frame.
    #[error(transparent)]
    Depth(#[from] DepthError),
}

/// The robot's joint positions over the last moments, for looking up the configuration at a
/// frame's capture time. A ring buffer of fixed capacity.
#[derive(Debug, Clone)]
pub struct JointHistory {
    n: usize,
    t: Vec<f64>,
    q: Vec<[f64; MAX_DOF]>,
    next: usize,
    len: usize,
    /// How far past the newest sample a time may be and still get the newest sample (s).
    pub max_extrapolation: f64,
}

impl JointHistory {
    /// A history of `capacity` samples of `n` joints (e.g. 0.5 s at 1 kHz = 500).
    pub fn new(n: usize, capacity: usize) -> Self {
        let capacity = capacity.max(2);
        JointHistory {
            n,
            t: vec![f64::NEG_INFINITY; capacity],
            q: vec![[0.0; MAX_DOF]; capacity],
            next: 0,
            len: 0,
            max_extrapolation: 0.01,
        }
    }

    /// Appends the configuration at time `t` (non-decreasing times; a sample older than the
    /// newest, or non-finite, is ignored).
    pub fn push(&mut self, t: f64, q: &[f64]) {
        if !t.is_finite() || q.len() != self.n || q.iter().any(|x| !x.is_finite()) {
            return;
        }
        if self.len > 0 && t < self.t[self.index(self.len - 1)] {
            return;
        }
        self.t[self.next] = t;
        self.q[self.next][..self.n].copy_from_slice(q);
        self.next = (self.next + 1) % self.t.len();
        self.len = (self.len + 1).min(self.t.len());
    }

    fn index(&self, k: usize) -> usize {
        // k-th oldest sample.
        (self.next + self.t.len() - self.len + k) % self.t.len()
    }

    /// The configuration at time `t`, linearly interpolated between the samples around it.
    pub fn at(&self, t: f64, out: &mut [f64]) -> Result<(), PerceptionError> {
        let n = self.n.min(out.len());
        let (from, to) = match self.len {
            0 => (f64::NAN, f64::NAN),
            l => (self.t[self.index(0)], self.t[self.index(l - 1)]),
        };
        if self.len == 0 || !(t >= from && t <= to + self.max_extrapolation) {
            return Err(PerceptionError::OutsideHistory { t, from, to });
        }
        if t >= to {
            out[..n].copy_from_slice(&self.q[self.index(self.len - 1)][..n]);
            return Ok(());
        }
        // Binary search for the last sample at or before t.
        let (mut lo, mut hi) = (0, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.t[self.index(mid)] <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (a, b) = (self.index(lo), self.index(hi));
        let span = self.t[b] - self.t[a];
        let w = if span > 0.0 { (t - self.t[a]) / span } else { 1.0 };
        for j in 0..n {
            out[j] = self.q[a][j] + (self.q[b][j] - self.q[a][j]) * w;
        }
        Ok(())
    }
}

/// The capsules self-removal takes out of a frame: the robot's collision model at its
/// configuration at the frame's capture time, looked up in the joint history. The one
/// definition of "where the robot was" for cleaning a frame, in `tandem ros` ([`SelfRemoval`])
/// and in the simulator (whose render threads then run the same [`FrameProcessor::process`]).
pub struct RobotCapsules {
    kin: KinematicsData,
    capsules: Vec<Capsule>,
}

impl RobotCapsules {
    /// Buffers for `model`.
    pub fn new(model: &RobotModel) -> Self {
        let zero = Capsule { a: Default::default(), b: Default::default(), radius: 0.0 };
        RobotCapsules {
            kin: KinematicsData::new(model),
            capsules: vec![zero; model.collision.len()],
        }
    }

    /// The capsules of `model` at its configuration at `stamp` per `history`.
    pub fn at(
        &mut self,
        model: &RobotModel,
        history: &JointHistory,
        stamp: f64,
    ) -> Result<&[Capsule], PerceptionError> {
        let n = model.dof();
        let mut q = [0.0; MAX_DOF];
        history.at(stamp, &mut q[..n])?;
        forward_kinematics(model, &mut self.kin, &q[..n], &[0.0; MAX_DOF][..n])
            .map_err(|e| PerceptionError::Depth(DepthError::InvalidPose(e.to_string())))?;
        for (i, c) in self.capsules.iter_mut().enumerate() {
            let (a, b, radius) = self.kin.collision_world(model, i).segment();
            *c = Capsule { a: a.coords, b: b.coords, radius };
        }
        Ok(&self.capsules)
    }
}

/// Robot self-removal for a set of cameras, at each frame's capture time.
pub struct SelfRemoval {
    model: RobotModel,
    capsules: RobotCapsules,
    cameras: Vec<Camera>,
    processors: Vec<FrameProcessor>,
    /// Padding, margins and the speckle filter.
    pub params: ProcessingParams,
}

impl SelfRemoval {
    /// A pipeline for `model` seen by `cameras`.
    pub fn new(model: RobotModel, cameras: Vec<Camera>, params: ProcessingParams) -> Self {
        let processors = cameras.iter().map(FrameProcessor::new).collect();
        SelfRemoval { capsules: RobotCapsules::new(&model), model, cameras, processors, params }
    }

    /// The cameras, in the order of their frames.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// Removes the robot (at its configuration at `stamp`, from `history`) and speckle from
    /// `image`, a frame of camera `camera`, in place.
    pub fn process(
        &mut self,
        camera: usize,
        image: &mut DepthImage,
        stamp: f64,
        history: &JointHistory,
    ) -> Result<ProcessStats, PerceptionError> {
        if camera >= self.cameras.len() {
            return Err(PerceptionError::NoCamera(camera));
        }
        let capsules = self.capsules.at(&self.model, history, stamp)?;
        Ok(self.processors[camera].process(&self.cameras[camera], &self.params, capsules, image)?)
    }
}
