use sim_server::world::SimWorld;
use sim_server::scene::SceneObject;
use sim_server::objects::*;
use rapier3d::prelude::Vector;
fn main() {
    let config = ipc_types::Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    w.add_object(&SceneObject{shape: ShapeKind::Cylinder, position_m:[0.5,0.0,0.0225], orientation_rpy:[1.5707963,0.0,0.0], color:[1,2,3], scale:1.0});
    {
    let b = w.phys.bodies.get_mut(w.objects()[0].body).unwrap();
    b.set_linvel(Vector::new(0.0, 0.094, 0.0), true);
    b.set_angvel(Vector::new(-4.16, 0.0, 0.0), true);
    }
    for k in 0..20 {
        w.run_for(0.1);
        let b = &w.phys.bodies[w.objects()[0].body];
        println!("{k} ke {:.2e} p {:?} v {:?} w {:?}", b.kinetic_energy(), b.translation(), b.linvel(), b.angvel());
    }
}
