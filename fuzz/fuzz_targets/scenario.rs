//! Scenario files: no panic; a rejected file gives a typed `ScenarioError`; an accepted one
//! builds a simulation (or gives a typed `SimError`) that runs its first cycles with finite
//! joint positions.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tandem_sim::{RunOptions, Scenario, Simulation};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let s = match Scenario::from_toml_str(text, "fuzz.toml") {
        Ok(s) => s,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let opts = RunOptions { duration_s: Some(0.05), ..RunOptions::default() };
    let mut sim = match Simulation::new(&s, &opts) {
        Ok(sim) => sim,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    for _ in 0..3 {
        match sim.step() {
            Ok(true) => {}
            _ => break,
        }
        // The state the cycle stepped from and the command it produced stay finite.
        let d = sim.controller().diagnostics();
        let (q, qdd) = (&d.q[..d.n], &d.qdd[..d.n]);
        assert!(q.iter().chain(qdd).all(|x| x.is_finite()), "{q:?} {qdd:?}");
    }
});
