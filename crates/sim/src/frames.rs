//! Depth frames rendered beside the control loop: a pool of render threads, each holding every
//! camera's simulator — render (robot included), sensor defects — and sharing each camera's
//! shipped processing — robot removal, speckle — so that a frame launched at its capture time `t_c` (with the scene and the
//! robot's configuration at `t_c`) is rendered while the loop runs the control cycles up to
//! its delivery at `t_c + latency`, and the cameras' frames are in flight on several cores.
//!
//! Frames render on any thread, in parallel; each camera's shipped processing is one
//! [`FrameProcessor`] shared by the threads, which clean that camera's frames in launch
//! (capture) order, one at a time: it keeps an occlusion memory of the camera's earlier frames
//! (docs/depth.md). So a frame depends only on its job (scene, robot, seed), its camera's fixed
//! noise table and its camera's earlier frames, never on which thread renders it or when: runs
//! repeat exactly for a seed on any machine.
//! Buffers travel with the jobs and come back for reuse, so steady state does not allocate.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;

use tandem_depth::{Camera, Capsule, DepthError, DepthImage, FrameProcessor, ProcessingParams};

use crate::camera::SimCamera;
use crate::geometry::Solid;
use crate::rng::Rng;
use crate::scenario::CameraSpec;

/// One frame: the job going out (scene and robot at the capture time, seed) and the result
/// coming back (processed image, noiseless depth), in the same buffers.
pub struct FrameJob {
    /// Camera index (scenario order).
    pub camera: usize,
    /// Frame index of its camera (capture time = index / rate).
    pub index: u64,
    /// Capture time \[s\].
    pub capture_time: f64,
    /// Seed of the frame's noise.
    pub seed: u64,
    /// What the camera sees at the capture time: moving bodies and the robot (the static ones
    /// are pre-rendered).
    pub scene: Vec<Solid>,
    /// The robot's capsules at the capture time (removed from the frame).
    pub robot: Vec<Capsule>,
    /// The whole world at the capture time (operator, obstacles), for the ground truth of the
    /// frame's clearances; filled by the caller, untouched by the renderer.
    pub world: Vec<Solid>,
    /// The processed frame (robot and speckle removed).
    pub image: DepthImage,
    /// The noiseless rendered depth, row-major `width × height` (+∞ = nothing).
    pub truth: Vec<f32>,
    /// Its number among its camera's launched frames (set by [`FrameFarm::launch`]): the order
    /// of cleaning.
    launch: u64,
}

impl FrameJob {
    /// Empty buffers for a frame of `camera`.
    pub fn for_camera(index: usize, camera: &Camera) -> FrameJob {
        let intr = camera.intrinsics();
        FrameJob {
            camera: index,
            index: 0,
            capture_time: 0.0,
            seed: 0,
            scene: Vec::with_capacity(64),
            robot: Vec::with_capacity(16),
            world: Vec::with_capacity(64),
            image: DepthImage::for_camera(camera),
            truth: vec![f32::INFINITY; (intr.width * intr.height) as usize],
            launch: 0,
        }
    }
}

/// One camera's shipped processing, shared by the render threads, and the launch number of the
/// frame whose turn it is.
struct Cleaner {
    processor: FrameProcessor,
    turn: u64,
}

/// Per camera, its [`Cleaner`] and the signal that the turn moved on.
type Cleaners = Arc<Vec<(Mutex<Cleaner>, Condvar)>>;

/// Renders `frame` with its camera's simulator (any thread, in parallel), then waits for its
/// turn at its camera's processor and cleans it there. The turn moves on even when rendering
/// failed, so a later frame never waits for one that will not come.
fn capture(
    sim: &mut SimCamera,
    cleaners: &Cleaners,
    frame: &mut FrameJob,
    params: &ProcessingParams,
) -> Result<(), DepthError> {
    let rendered = sim
        .render(&frame.scene, &mut Rng::new(frame.seed), &mut frame.image)
        .and_then(|()| sim.swap_truth(&mut frame.truth));
    let (lock, moved) = &cleaners[frame.camera];
    let mut cleaner = lock.lock().unwrap_or_else(PoisonError::into_inner);
    while cleaner.turn != frame.launch {
        cleaner = moved.wait(cleaner).unwrap_or_else(PoisonError::into_inner);
    }
    let cleaned = rendered.and_then(|()| {
        cleaner.processor.process(sim.camera(), params, &frame.robot, &mut frame.image).map(drop)
    });
    cleaner.turn += 1;
    moved.notify_all();
    cleaned
}

type Done = (FrameJob, Result<(), DepthError>);

/// The render threads.
pub struct FrameFarm {
    cameras: Vec<Camera>,
    jobs: Option<Sender<FrameJob>>,
    /// Per camera, the frames launched so far.
    launched: Vec<u64>,
    done: Receiver<Done>,
    /// Frames rendered but not yet asked for (another camera's, or out of order).
    finished: Vec<Done>,
    threads: Vec<JoinHandle<()>>,
    in_flight: usize,
}

/// Where the render threads run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Placement {
    /// As fast as possible: one thread per core, at least two (so a frame renders while the
    /// loop runs even on one core), at most four (more frames than that are never in flight).
    #[default]
    Foreground,
    /// Behind a wall-clock loop (a robot link, an operator interface): the threads at the
    /// least priority ([`tandem_rt::lower_current_thread_priority`]), one core left to the loop
    /// and its peer (e.g. a KRC simulator on the same machine), so one thread per further core,
    /// at least one, at most two (30 frames a second take a tenth of a core). With `loop_cpu`
    /// (the CPU the loop is pinned to) the threads run on the other CPUs only: a time-shared
    /// loop thread, once preempted, could otherwise wait for a scheduler tick behind them.
    Background {
        /// The loop's CPU, kept free of render threads.
        loop_cpu: Option<usize>,
    },
}

impl Placement {
    /// The CPUs the render threads are restricted to (`None`: no restriction).
    fn cpus(self) -> Option<Vec<usize>> {
        let Placement::Background { loop_cpu: Some(c) } = self else { return None };
        let others: Vec<usize> =
            tandem_rt::allowed_cpus().into_iter().filter(|&x| x != c).collect();
        (!others.is_empty()).then_some(others)
    }

    fn thread_count(self, cpus: Option<&[usize]>) -> usize {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        match (self, cpus) {
            (Placement::Foreground, _) => cores.clamp(2, 4),
            (Placement::Background { .. }, Some(c)) => c.len().clamp(1, 2),
            (Placement::Background { .. }, None) => cores.saturating_sub(1).clamp(1, 2),
        }
    }
}

impl FrameFarm {
    /// Render threads for the scenario's cameras; `static_solids` are pre-rendered once per
    /// camera and thread; `noise_seed` seeds every camera's noise table; `placement`: the
    /// threads' number, priority and CPUs.
    pub fn new(
        specs: &[CameraSpec],
        static_solids: &[Solid],
        params: ProcessingParams,
        noise_seed: u64,
        placement: Placement,
    ) -> Result<FrameFarm, DepthError> {
        params.validate()?;
        let build = || -> Result<Vec<SimCamera>, DepthError> {
            specs
                .iter()
                .enumerate()
                .map(|(i, spec)| {
                    let mut sim = SimCamera::from_spec(spec)?;
                    sim.seed_noise(frame_seed(noise_seed, i, u64::MAX));
                    sim.set_static(static_solids)?;
                    Ok(sim)
                })
                .collect()
        };
        let first = build()?;
        let cameras: Vec<Camera> = first.iter().map(|sim| sim.camera().clone()).collect();
        let cleaners: Cleaners = Arc::new(
            cameras
                .iter()
                .map(|c| {
                    (
                        Mutex::new(Cleaner { processor: FrameProcessor::new(c), turn: 0 }),
                        Condvar::new(),
                    )
                })
                .collect(),
        );
        let (job_tx, job_rx) = channel::<FrameJob>();
        let job_rx = Arc::new(Mutex::new(job_rx));
        let (done_tx, done) = channel::<Done>();
        let mut threads = Vec::new();
        let mut sims = Some(first);
        let cpus = placement.cpus();
        let count = if specs.is_empty() { 0 } else { placement.thread_count(cpus.as_deref()) };
        for i in 0..count {
            let mut cams = match sims.take() {
                Some(p) => p,
                None => build()?,
            };
            let (rx, tx, cpus) = (job_rx.clone(), done_tx.clone(), cpus.clone());
            let cleaners = cleaners.clone();
            let thread = std::thread::Builder::new()
                .name(format!("tandem-render-{i}"))
                .spawn(move || {
                    if let Some(c) = &cpus {
                        // Best effort: the CPUs are this process's own.
                        let _ = tandem_rt::pin_current_thread(c);
                    }
                    if placement != Placement::Foreground {
                        tandem_rt::lower_current_thread_priority();
                    }
                    loop {
                        // The lock is held only to take the next job.
                        let job = rx.lock().map_err(|_| ()).and_then(|r| r.recv().map_err(|_| ()));
                        let Ok(mut frame) = job else { return };
                        let sim = &mut cams[frame.camera];
                        let result = capture(sim, &cleaners, &mut frame, &params);
                        if tx.send((frame, result)).is_err() {
                            return;
                        }
                    }
                })
                .map_err(|_| DepthError::InvalidGeometry("cannot start a render thread"))?;
            threads.push(thread);
        }
        Ok(FrameFarm {
            launched: vec![0; cameras.len()],
            cameras,
            jobs: Some(job_tx),
            done,
            finished: Vec::new(),
            threads,
            in_flight: 0,
        })
    }

    /// The calibrated cameras (scenario order).
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// Starts rendering `frame` (its `camera`, `index`, `seed`, `scene` and `robot` filled in).
    pub fn launch(&mut self, mut frame: FrameJob) -> Result<(), DepthError> {
        if frame.camera >= self.cameras.len() {
            return Err(DepthError::InvalidGeometry("frame of an unknown camera"));
        }
        let frame_camera = frame.camera;
        frame.launch = self.launched[frame_camera];
        self.jobs
            .as_ref()
            .and_then(|j| j.send(frame).ok())
            .ok_or(DepthError::InvalidGeometry("the render threads have stopped"))?;
        self.launched[frame_camera] += 1;
        self.in_flight += 1;
        Ok(())
    }

    /// Waits for frame `index` of `camera` (launched before) and returns it.
    pub fn collect(&mut self, camera: usize, index: u64) -> Result<FrameJob, DepthError> {
        self.take(camera, index, true).map(|f| f.expect("a blocking take returns a frame"))
    }

    /// Frame `index` of `camera` if it has been rendered, without waiting.
    pub fn try_collect(
        &mut self,
        camera: usize,
        index: u64,
    ) -> Result<Option<FrameJob>, DepthError> {
        self.take(camera, index, false)
    }

    fn take(
        &mut self,
        camera: usize,
        index: u64,
        wait: bool,
    ) -> Result<Option<FrameJob>, DepthError> {
        loop {
            if let Some(k) =
                self.finished.iter().position(|(f, _)| f.camera == camera && f.index == index)
            {
                let (frame, result) = self.finished.swap_remove(k);
                self.in_flight -= 1;
                return result.map(|()| Some(frame));
            }
            if self.in_flight == self.finished.len() {
                return Err(DepthError::InvalidGeometry("frame collected but never launched"));
            }
            let done = if wait {
                self.done.recv().map_err(|_| ())
            } else {
                match self.done.try_recv() {
                    Ok(d) => Ok(d),
                    Err(std::sync::mpsc::TryRecvError::Empty) => return Ok(None),
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => Err(()),
                }
            };
            let done = done.map_err(|()| DepthError::InvalidGeometry("a render thread stopped"))?;
            self.finished.push(done);
        }
    }
}

impl Drop for FrameFarm {
    fn drop(&mut self) {
        self.jobs = None;
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The seed of frame `index` of `camera` in a run seeded `seed` (SplitMix64 of the three).
pub fn frame_seed(seed: u64, camera: usize, index: u64) -> u64 {
    let mut z = seed
        ^ (camera as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
        ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn spec() -> CameraSpec {
        toml::from_str("position = [2.0, 0.0, 0.8]\nlook_at = [0.0, 0.0, 0.5]").unwrap()
    }

    fn job(farm: &FrameFarm, index: u64, seed: u64) -> FrameJob {
        let mut f = FrameJob::for_camera(0, &farm.cameras()[0]);
        f.index = index;
        f.seed = seed;
        f.scene.push(Solid::sphere(Vector3::new(0.3, 0.0, 0.5), 0.2));
        f.scene.push(Solid::Capsule {
            a: Vector3::new(0.0, 0.3, 0.2),
            b: Vector3::new(0.0, 0.3, 0.9),
            radius: 0.06,
        });
        f.robot.push(Capsule {
            a: Vector3::new(0.0, 0.3, 0.2),
            b: Vector3::new(0.0, 0.3, 0.9),
            radius: 0.06,
        });
        f
    }

    #[test]
    fn a_frame_is_the_same_whichever_thread_renders_it_and_in_any_order() {
        let mut farm =
            FrameFarm::new(&[spec()], &[], ProcessingParams::default(), 7, Placement::Foreground)
                .unwrap();
        // Eight frames in flight at once, collected in reverse order; then frame 3 again alone.
        for i in 0..8 {
            farm.launch(job(&farm, i, frame_seed(1, 0, i))).unwrap();
        }
        let frames: Vec<FrameJob> = (0..8).rev().map(|i| farm.collect(0, i).unwrap()).collect();
        farm.launch(job(&farm, 3, frame_seed(1, 0, 3))).unwrap();
        let again = loop {
            // Without waiting: nothing until it is rendered, then the frame once.
            if let Some(f) = farm.try_collect(0, 3).unwrap() {
                break f;
            }
            std::thread::yield_now();
        };
        assert!(farm.try_collect(0, 3).is_err());
        let third = &frames[4];
        assert_eq!(third.index, 3);
        assert_eq!(third.image, again.image);
        assert_eq!(third.truth, again.truth);
        // A reading of the ball survives; the robot's capsule is removed; noise differs
        // between frames (other seeds).
        assert!(third.image.valid_count() > 1000);
        assert_ne!(frames[0].image, frames[1].image);
        let cam = &farm.cameras()[0];
        let (u, v) = cam.intrinsics().project(&cam.world_to_cam(&Vector3::new(0.0, 0.3, 0.55)));
        assert!(third.truth[v.round() as usize * 640 + u.round() as usize].is_finite());
        assert_eq!(third.image.get(u.round() as u32, v.round() as u32), None);
    }

    /// With the robot moving from frame to frame and twelve frames in flight on the render
    /// threads at once, every frame is cleaned as one processor fed the frames in order cleans
    /// it (the occlusion memory sees the camera's frames in launch order), and the memory acted.
    #[test]
    fn a_cameras_frames_are_cleaned_in_launch_order() {
        let mut farm =
            FrameFarm::new(&[spec()], &[], ProcessingParams::default(), 7, Placement::Foreground)
                .unwrap();
        let moving = |i: u64| {
            let mut f = job(&farm, i, frame_seed(2, 0, i));
            let y = 0.3 - 0.04 * i as f64;
            let arm = Capsule {
                a: Vector3::new(0.0, y, 0.2),
                b: Vector3::new(0.0, y, 0.9),
                radius: 0.06,
            };
            // The ball behind the arm's path as the camera sees it.
            f.scene[0] = Solid::sphere(Vector3::new(-0.3, 0.0, 0.5), 0.2);
            f.scene[1] = Solid::Capsule { a: arm.a, b: arm.b, radius: arm.radius };
            f.robot[0] = arm;
            f
        };
        let jobs: Vec<FrameJob> = (0..12).map(moving).collect();
        let mut sim = SimCamera::from_spec(&spec()).unwrap();
        sim.seed_noise(frame_seed(7, 0, u64::MAX));
        sim.set_static(&[]).unwrap();
        let mut processor = FrameProcessor::new(sim.camera());
        let mut expected = Vec::new();
        let mut restored = 0;
        for f in &jobs {
            let mut raw = DepthImage::for_camera(sim.camera());
            sim.render(&f.scene, &mut Rng::new(f.seed), &mut raw).unwrap();
            let params = ProcessingParams::default();
            restored +=
                processor.process(sim.camera(), &params, &f.robot, &mut raw).unwrap().restored;
            expected.push(raw);
        }
        assert!(restored > 0, "the moving arm covers the ball it saw");
        for f in jobs {
            farm.launch(f).unwrap();
        }
        for (i, want) in expected.iter().enumerate() {
            assert_eq!(&farm.collect(0, i as u64).unwrap().image, want, "frame {i}");
        }
    }

    #[test]
    fn a_frame_never_launched_is_an_error_not_a_hang() {
        let mut farm =
            FrameFarm::new(&[spec()], &[], ProcessingParams::default(), 7, Placement::Foreground)
                .unwrap();
        assert!(farm.collect(0, 0).is_err());
        farm.launch(job(&farm, 0, 1)).unwrap();
        assert!(farm.collect(0, 1).is_err());
        assert!(farm.collect(0, 0).is_ok());
        let mut bad = job(&farm, 0, 1);
        bad.camera = 3;
        assert!(farm.launch(bad).is_err());
    }

    /// The render threads' CPUs and scheduling policy, read from /proc.
    #[cfg(target_os = "linux")]
    fn render_threads() -> Vec<(Vec<usize>, String)> {
        let mut found = Vec::new();
        for task in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
            let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
            if !comm.starts_with("tandem-render") {
                continue;
            }
            let status = std::fs::read_to_string(task.path().join("status")).unwrap();
            let list = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap();
            let mut cpus = Vec::new();
            for part in list.trim().split(',') {
                let (a, b) = part.split_once('-').unwrap_or((part, part));
                cpus.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap());
            }
            let sched = std::fs::read_to_string(task.path().join("sched")).unwrap_or_default();
            let policy = sched.lines().find(|l| l.starts_with("policy")).unwrap_or("").to_owned();
            found.push((cpus, policy));
        }
        found
    }

    /// Behind a loop pinned to a CPU, the render threads run on the others only and at the
    /// least priority (`SCHED_IDLE` is policy 5), and still render.
    #[cfg(target_os = "linux")]
    #[test]
    fn background_render_threads_keep_off_the_loops_cpu() {
        let cpus = tandem_rt::allowed_cpus();
        let loop_cpu = cpus[0];
        let placement = Placement::Background { loop_cpu: Some(loop_cpu) };
        let mut farm =
            FrameFarm::new(&[spec()], &[], ProcessingParams::default(), 7, placement).unwrap();
        farm.launch(job(&farm, 0, 1)).unwrap();
        assert!(farm.collect(0, 0).unwrap().image.valid_count() > 1000);
        // Other tests of this binary may run farms at the same time: look at this farm's
        // threads only, the ones restricted to fewer CPUs than the process has.
        let threads = render_threads();
        let ours: Vec<_> = threads.iter().filter(|(c, _)| c.len() < cpus.len()).collect();
        if cpus.len() >= 2 {
            assert!(!ours.is_empty(), "{threads:?}");
            for (c, policy) in ours {
                assert!(!c.contains(&loop_cpu), "{c:?}");
                assert!(policy.ends_with(" 5") || policy.ends_with(":5"), "{policy}");
            }
        } else {
            assert!(ours.is_empty(), "one CPU: nothing to keep off: {threads:?}");
        }
        assert_eq!(
            placement.thread_count(placement.cpus().as_deref()),
            (cpus.len() - 1).clamp(1, 2)
        );
    }
}
