//! Simulate a scenario and print the angle at a few times:
//! `cargo run --release -p pamexo --example simulate [preset-or-file]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arg = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "wrist-paper".into());
    let (scenario, _) = pamexo_scenario::load(&arg)?;
    let sim = &scenario.simulation;
    let trace = pamexo_sim::simulate(sim, &scenario.solver)?;
    let columns = trace.columns(&sim.model, &sim.schedule);
    let theta = &columns
        .iter()
        .find(|c| c.name == "theta_fe_deg")
        .ok_or("no theta_fe_deg column")?
        .values;
    for r in (0..trace.len()).step_by(trace.len() / 10 + 1) {
        println!(
            "t = {:6.3} s  theta_fe = {:8.3} deg",
            trace.times[r], theta[r]
        );
    }
    println!(
        "{} steps, {} rhs evaluations",
        trace.stats.accepted_steps, trace.stats.rhs_evaluations
    );
    Ok(())
}
