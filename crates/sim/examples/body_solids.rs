//! The operator's body, as the simulated world poses it, for analysis tools
//! (`scripts/hidden-surface`, docs/validation.md "Findings"):
//!
//!     cargo run --release -p tandem-sim --example body_solids -- SCENARIO OUT.csv
//!
//! writes one row per body part (docs/scenarios.md, the operator's 13 solids) per control cycle
//! of the scenario, at the times `tandem run` records (`t = k · period`): `t, part, ax, ay, az,
//! bx, by, bz, radius` in the world frame (a sphere has `a = b`). The body moves by its script
//! alone (paths, look-at points, reaches), never by the robot, so no simulation is needed.

use std::io::Write;

use tandem_sim::geometry::Solid;
use tandem_sim::operator::PARTS;
use tandem_sim::{Scenario, World};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scenario, out] = args.as_slice() else {
        return Err("usage: body_solids SCENARIO OUT.csv".into());
    };
    let scenario = Scenario::resolve(scenario)?;
    let world = World::new(&scenario)?;
    let period = scenario.controller.period;
    let cycles = (scenario.duration_s / period).round() as usize;
    let mut file = std::io::BufWriter::new(std::fs::File::create(out)?);
    writeln!(file, "t,part,ax,ay,az,bx,by,bz,radius")?;
    let mut scene = Vec::new();
    for k in 0..=cycles {
        let t = k as f64 * period;
        world.scene(t, &mut scene);
        for (part, solid) in PARTS.iter().zip(&scene) {
            let Solid::Capsule { a, b, radius } = *solid else {
                return Err(format!("{part}: not a capsule or sphere").into());
            };
            writeln!(file, "{t},{part},{},{},{},{},{},{},{radius}", a.x, a.y, a.z, b.x, b.y, b.z)?;
        }
    }
    file.flush()?;
    Ok(())
}
