//! Drive the simulated wrist through the safety supervisor with a simple bang-bang controller
//! that flexes to -5 degrees and holds: `cargo run --release -p pamexo --example supervised`.
//! The supervisor passes each command while it is safe and reacts (and says so) when not.

use pamexo_model::ValveState::{Block, Charge, Exhaust};
use pamexo_therapy::stepper::Stepper;
use pamexo_therapy::Profile;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (scenario, _) = pamexo_scenario::load("wrist-paper")?;
    let mut plant = Stepper::simulated(&scenario, Profile::load("passive")?, 1e-3)?;
    let target = -5f64.to_radians();
    for step in 0..300 {
        let s = plant.sensors();
        // extensor (fe_ext) out to flex, back in to return; ru held
        let fe_ext = if s.angle[0] > target + 0.2f64.to_radians() {
            Exhaust
        } else if s.angle[0] < target - 0.2f64.to_radians() {
            Charge
        } else {
            Block
        };
        let out = plant.step(&[fe_ext, Block, Block, Block], 0.01)?;
        for e in &out.events {
            println!(
                "t = {:.3} s: supervisor {}: {} -> {}",
                e.time,
                e.kind.name(),
                e.cause,
                e.reaction.name()
            );
        }
        if step % 50 == 0 {
            println!(
                "t = {:.2} s  theta_fe = {:6.2} deg  p_fe_ext = {:.2} bar",
                out.sensors.time,
                out.sensors.angle[0].to_degrees(),
                out.sensors.pressure[0] / 1e5
            );
        }
    }
    println!("breaches: {}", plant.breaches().len());
    Ok(())
}
