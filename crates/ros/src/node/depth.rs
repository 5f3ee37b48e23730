//! The depth thread: depth images and camera info, checked and converted, each frame cleaned of
//! the robot at its capture time (the joint history fed by the input thread, or the FRI link's
//! state of every cycle), the set handed to the control loop.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::Receiver;

use ros2_client::dds::Subscription;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use tandem_control::handover::{Reader, Writer};
use tandem_control::perception::{JointHistory, SelfRemoval};
use tandem_control::runtime::{DepthFrames, LatestFrame, set_stamp};
use tandem_depth::{Camera, DepthImage};

use super::inputs::{Input, drain};
use super::{POLL_TIMEOUT, Shared};
use crate::convert::{self, JointSample, Rejection};
use crate::msg::{CameraInfo, Image};

/// The depth thread's subscriptions, pipeline and hand-over.
pub(super) struct DepthThread {
    pub(super) shared: Arc<Shared>,
    pub(super) joints: JointSource,
    /// Image and camera-info subscriptions, and the frame id, of each camera.
    pub(super) cameras: Vec<(Subscription<Image>, Option<Subscription<CameraInfo>>, String)>,
    pub(super) removal: SelfRemoval,
    pub(super) history: JointHistory,
    /// The robot's joints.
    pub(super) n: usize,
    pub(super) writer: Writer<DepthFrames>,
}

/// Where the depth thread's joint history comes from.
pub(super) enum JointSource {
    /// The joint states the input thread accepted, every one (a bounded queue it never blocks
    /// on: when the depth thread falls behind by a whole history, samples are dropped).
    Topic(Receiver<JointSample>),
    /// The FRI link: the state of each control cycle (read when the thread wakes, ≥ 30 Hz
    /// with a camera).
    Link(Reader<JointSample>),
}

impl DepthThread {
    pub(super) fn run(self) {
        let DepthThread {
            shared: s,
            mut joints,
            mut cameras,
            mut removal,
            mut history,
            n,
            mut writer,
        } = self;
        let Ok(mut poll) = Poll::new() else { return };
        let reg = poll.registry();
        let mut ok = true;
        for (i, (img, info, _)) in cameras.iter_mut().enumerate() {
            ok &= reg.register(img, Token(1 + 2 * i), Interest::READABLE).is_ok();
            if let Some(info) = info {
                ok &= reg.register(info, Token(2 + 2 * i), Interest::READABLE).is_ok();
            }
        }
        if !ok {
            tracing::error!("tandem ros: cannot poll the depth subscriptions");
            return;
        }
        let cams: Vec<Camera> = removal.cameras().to_vec();
        let mut frames: Vec<DepthImage> = cams.iter().map(DepthImage::for_camera).collect();
        // Each message is decoded and cleaned here, and becomes the camera's frame only when
        // both succeed: a frame the history cannot clean never reaches the step, not even a
        // hand-over slot that copies the camera's buffer later.
        let mut scratch: Vec<DepthImage> = cams.iter().map(DepthImage::for_camera).collect();
        let mut stamps = vec![f64::NAN; cams.len()];
        let mut versions = vec![0_u64; cams.len()];
        let mut consistent = vec![true; cams.len()];
        let mut events = Events::with_capacity(16);
        while !s.stop.load(Ordering::Relaxed) {
            if poll.poll(&mut events, Some(POLL_TIMEOUT)).is_err() {
                continue;
            }
            match &mut joints {
                JointSource::Topic(queue) => {
                    while let Ok(j) = queue.try_recv() {
                        history.push(j.t, &j.q[..n]);
                    }
                }
                JointSource::Link(r) => {
                    let (j, fresh) = r.latest();
                    if fresh && j.t.is_finite() {
                        history.push(j.t, &j.q[..n]);
                    }
                }
            }
            let mut fresh = false;
            for (i, (img, info, frame_id)) in cameras.iter().enumerate() {
                if let Some(info) = info {
                    drain(info, &s.inputs, Some(Input::CameraInfo), |m| {
                        s.inputs.received(Input::CameraInfo);
                        consistent[i] = match convert::check_camera_info(&m, &cams[i], frame_id) {
                            Ok(()) => true,
                            Err(e) => {
                                s.inputs.rejected(Input::CameraInfo, &e);
                                false
                            }
                        };
                    });
                }
                drain(img, &s.inputs, Some(Input::Depth), |m| {
                    s.inputs.received(Input::Depth);
                    let result = if consistent[i] {
                        convert::depth_image(&m, &cams[i], frame_id, &s.clock, &mut scratch[i])
                            .and_then(|t| {
                                removal
                                    .process(i, &mut scratch[i], t, &history)
                                    .map(|_| t)
                                    .map_err(|e| Rejection::Depth(e.to_string()))
                            })
                    } else {
                        Err(Rejection::CameraInconsistent)
                    };
                    match result {
                        Ok(t) => {
                            std::mem::swap(&mut frames[i], &mut scratch[i]);
                            stamps[i] = t;
                            versions[i] += 1;
                            fresh = true;
                        }
                        Err(e) => s.inputs.rejected(Input::Depth, &e),
                    }
                });
            }
            if fresh && set_stamp(&stamps).is_some() {
                writer.publish_with(|d| {
                    d.update_from(frames.iter().zip(&versions).zip(&stamps).map(
                        |((image, &version), &captured)| LatestFrame {
                            image: Some(image),
                            version,
                            captured,
                        },
                    ))
                });
            }
        }
    }
}
