use sim_server::world::SimWorld;
fn main() {
    let config = ipc_types::Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    let t = std::time::Instant::now();
    w.reset_random(3, 30);
    println!("reset {:?} steps/tick {}", t.elapsed(), w.steps_per_tick());
    for k in 0..20 {
        for (i, o) in w.objects().iter().enumerate() {
            let b = &w.phys.bodies[o.body];
            if b.kinetic_energy() > 1e-5 {
            println!("{k} {i} {:?} ke {:.2e} p {:?} v {:?} w {:?}", o.shape, b.kinetic_energy(), b.translation(), b.linvel(), b.angvel());
            }
        }
        w.run_for(0.25);
    }
}
