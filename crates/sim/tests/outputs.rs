//! The files of a run: summary.json has exactly issue 6's keys, the CSV is rectangular, the
//! MCAP reads back with every topic and well-formed CDR, the plots and the report exist.

use std::collections::BTreeMap;

use tandem_sim::{RunOptions, Scenario, Summary, output, run};

#[test]
fn a_short_run_writes_every_output() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let options =
        RunOptions { duration_s: Some(1.5), keep_frame_every: 15, ..RunOptions::default() };
    let record = run(&scenario, &options).unwrap();
    let summary = Summary::of(&record);
    let dir = std::env::temp_dir().join(format!("tandem-sim-outputs-{}", std::process::id()));
    let files =
        output::write_all(&record, &summary, &dir, output::Outputs { plots: true, mcap: true })
            .unwrap();
    for f in [
        "timeseries.csv",
        "summary.json",
        "report.md",
        "run.mcap",
        "position_error.png",
        "view_3d.svg",
    ] {
        assert!(files.iter().any(|x| x == f), "{f} missing from {files:?}");
        assert!(dir.join(f).metadata().unwrap().len() > 0, "{f} empty");
    }
    // summary.json: exactly the keys of issue 6, and the guard's interventions at the simulated
    // robot's port (issue 14).
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let keys = |v: &serde_json::Value| {
        v.as_object().unwrap().keys().cloned().collect::<Vec<_>>().join(",")
    };
    assert_eq!(
        keys(&json),
        "bound_violations,deadline_misses,guard_interventions,min_clearance_m,pointing_error,position_error,realtime_factor,reconvergence_s,scenario,sim_time_s,wall_time_s"
    );
    assert_eq!(keys(&json["bound_violations"]), "acceleration,position,velocity");
    assert_eq!(keys(&json["position_error"]), "max_unobstructed_m,rms_unobstructed_m,settled_m");
    assert_eq!(keys(&json["pointing_error"]), "rms_unobstructed_rad");
    assert_eq!(keys(&json["min_clearance_m"]), "human,obstacles");
    assert!(json["reconvergence_s"].is_array());
    // CSV: one row per cycle, every row as wide as the header.
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let width = lines.next().unwrap().split(',').count();
    let rows: Vec<_> = lines.collect();
    assert_eq!(rows.len(), record.rows.len());
    assert!(rows.iter().all(|l| l.split(',').count() == width));
    // MCAP: every topic present; JointState CDR starts with the encapsulation header, the
    // stamp and the joint names.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut topics: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *topics.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == "/joint_states" && topics["/joint_states"] == 2 {
            let d = &m.data;
            assert_eq!(&d[..4], &[0, 1, 0, 0]);
            let sec = i32::from_le_bytes(d[4..8].try_into().unwrap());
            let nsec = u32::from_le_bytes(d[8..12].try_into().unwrap());
            assert_eq!((sec, nsec), (0, 20_000_000)); // the second message, 4 cycles in
            let frame_len = u32::from_le_bytes(d[12..16].try_into().unwrap());
            assert_eq!(frame_len, 1); // empty frame_id: just the NUL
            let names = u32::from_le_bytes(d[20..24].try_into().unwrap());
            assert_eq!(names, 7);
            let len = u32::from_le_bytes(d[24..28].try_into().unwrap()) as usize;
            assert_eq!(&d[28..28 + len - 1], b"lwr4_a1");
        }
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "ros2msg");
    }
    for t in [
        "/joint_states",
        "/tf",
        "/head/pose",
        "/target",
        "/ee",
        "/distances",
        "/diagnostics",
        "/camera/depth/image_raw",
    ] {
        assert!(topics.get(t).copied().unwrap_or(0) > 0, "{t}: {topics:?}");
    }
    assert_eq!(topics["/joint_states"], record.rows.len().div_ceil(4));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn two_cameras_feed_the_controller() {
    let base = tandem_sim::scenario::BUILTIN[0].1;
    let text = base.replacen(
        "[tracker]",
        "[[camera]]\nposition = [1.06, 1.06, 0.4]\nlook_at = [0.2, 0.0, 0.5]\nlatency_s = 0.03\n\n[tracker]",
        1,
    );
    let scenario = Scenario::from_toml_str(&text, "two-cameras").unwrap();
    assert_eq!(scenario.camera.len(), 2);
    let record =
        run(&scenario, &RunOptions { duration_s: Some(1.0), ..RunOptions::default() }).unwrap();
    // After the first frames of both cameras (latency 40 ms), depth is never stale or rejected.
    let stale = tandem_control::StepStatus::DEPTH_STALE.bits()
        | tandem_control::StepStatus::DEPTH_REJECTED.bits();
    assert!(
        record.rows.iter().filter(|r| r.diag.t > 0.1).all(|r| r.diag.status.bits() & stale == 0)
    );
    assert!(record.rows.iter().take(5).all(|r| r.diag.status.bits() & stale != 0));
}
