//! `RosNode::start` refuses a bad set-up with a clear error before it joins any DDS domain.

use std::path::Path;

use tandem_ros::{NodeError, RosConfig, RosNode};

fn setup_error(text: &str, dir: &Path) -> String {
    let config = RosConfig::from_toml_str(text, dir).unwrap();
    match RosNode::start(&config, Vec::new()) {
        Err(NodeError::Setup(m)) => m,
        Err(e) => panic!("expected a set-up error, got {e}"),
        Ok(_) => panic!("started with {text}"),
    }
}

#[test]
fn bad_setups_are_errors() {
    let dir = std::env::temp_dir().join(format!("tandem-ros-start-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    assert!(setup_error("[robot]\nmodel = \"no-such-robot\"", &dir).contains("no-such-robot"));
    let m = setup_error("[robot]\njoint_names = [\"a\", \"b\"]", &dir);
    assert!(m.contains("2 joint names") && m.contains("7 joints"), "{m}");
    let m = setup_error("[robot]\nparams = \"missing.toml\"", &dir);
    assert!(m.contains("missing.toml"), "{m}");
    std::fs::write(dir.join("bad-params.toml"), "period = -1.0\n").unwrap();
    assert!(!setup_error("[robot]\nparams = \"bad-params.toml\"", &dir).is_empty());
    let cam = "[[camera]]\nfile = \"cam.toml\"\nimage_topic = \"/d\"";
    assert!(setup_error(cam, &dir).contains("cam.toml"));
    std::fs::write(dir.join("cam.toml"), "[intrinsics]\nwidth = 0\n").unwrap();
    assert!(!setup_error(cam, &dir).is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}
