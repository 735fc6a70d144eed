//! The URDF kinematics (hrc-kinematics) and the MJCF evaluated by MuJoCo describe the
//! same arm: every link frame, the flange, the TCP and every collision capsule agree to
//! 1e-9 m over 10 000 random configurations.

use std::path::Path;

use hrc_config::Seeded;
use hrc_kinematics::{KinematicsData, RobotModel};
use mujoco_rs::prelude::*;
use nalgebra::{Point3, Vector3, Vector6};

#[test]
fn urdf_and_mjcf_forward_kinematics_agree() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = RobotModel::from_urdf_file(&root.join("models/urdf/ur10e.urdf"), "tcp").expect("URDF");
    let mj = MjModel::from_xml(root.join("models/mjcf/scene.xml")).expect("MJCF");
    let mut data = MjData::new(&mj);
    let mut kin = KinematicsData::new(&model);

    let site = |n: &str| mj.name_to_id(MjtObjBase::mjOBJ_SITE, n).expect("site");
    let (tcp, tool0) = (site("tcp"), site("tool0"));
    let bodies: Vec<(usize, usize)> = model
        .frame_names
        .iter()
        .enumerate()
        .filter_map(|(k, n)| mj.name_to_id(MjtObjBase::mjOBJ_BODY, n).map(|b| (k, b)))
        .collect();
    assert_eq!(bodies.len(), 8, "base, six links and tool0 are bodies in the MJCF");
    let geoms: Vec<usize> = model
        .capsules
        .iter()
        .map(|c| mj.name_to_id(MjtObjBase::mjOBJ_GEOM, &c.name).expect("a geom per URDF capsule"))
        .collect();

    let mut rng = Seeded::new(0x1234_5678_9abc_def1);
    let mut worst = 0.0f64;
    for _ in 0..10_000 {
        let q = Vector6::from_fn(|i, _| rng.range(model.q_min_rad[i], model.q_max_rad[i]));
        data.qpos_mut()[..6].copy_from_slice(q.as_slice());
        data.kinematics();
        model.forward(&q, &mut kin);

        let mut check = |a: Point3<f64>, b: [f64; 3], what: &str| {
            let err = (a - Point3::from(b)).norm();
            worst = worst.max(err);
            assert!(err < 1e-9, "{what} differs by {err} m at q = {q:?}");
        };
        check(kin.tcp_world, data.site_xpos()[tcp], "tcp");
        check(
            kin.frames_world[model.frame_index("tool0").expect("tool0")].translation.vector.into(),
            data.site_xpos()[tool0],
            "tool0",
        );
        for &(k, b) in &bodies {
            check(kin.frames_world[k].translation.vector.into(), data.xpos()[b], &model.frame_names[k]);
        }
        for (c, &g) in geoms.iter().enumerate() {
            // A MuJoCo capsule: centre geom_xpos, axis = third column of geom_xmat (row-major).
            let cap = kin.capsules_world[c];
            let m = data.geom_xmat()[g];
            let axis = Vector3::new(m[2], m[5], m[8]);
            let half = (cap.b - cap.a).norm() / 2.0;
            let center = Point3::from(data.geom_xpos()[g]);
            let (e1, e2) = (center - axis * half, center + axis * half);
            // fromto in the MJCF may run either way along the axis.
            let err = ((cap.a - e1).norm() + (cap.b - e2).norm()).min((cap.a - e2).norm() + (cap.b - e1).norm());
            worst = worst.max(err);
            assert!(err < 2e-9, "capsule {} differs by {err} m", model.capsules[c].name);
            assert!((mj.geom_size()[g][0] - cap.radius_m).abs() < 1e-15, "radius of {}", model.capsules[c].name);
        }
    }
    println!("largest difference over 10 000 configurations: {worst:.3e} m");
}
