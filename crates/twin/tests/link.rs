//! MuJoCo is linked, is the pinned version, and simulates.

use hrc_twin::{MUJOCO_VERSION, Model, TwinError, check_mujoco, loaded_mujoco_version};

const PENDULUM: &str = r#"<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/>
    </body>
  </worldbody>
</mujoco>"#;

#[test]
fn the_pinned_mujoco_is_loaded() {
    assert_eq!(loaded_mujoco_version(), MUJOCO_VERSION);
    check_mujoco().expect("pinned version");
}

#[test]
fn a_model_compiles_and_steps() {
    let m = Model::from_xml_str(PENDULUM).expect("valid MJCF");
    assert_eq!(m.nq(), 1);
    assert_eq!(m.timestep_s(), 0.002);
    let t = m.simulate_from_rest(500);
    assert!((t - 1.0).abs() < 1e-9, "500 steps of 2 ms: {t}");
}

#[test]
fn a_bad_model_is_an_error_with_mujocos_reason() {
    let e = Model::from_xml_str("<mujoco><worldbody><geom type=\"nonsense\"/></worldbody></mujoco>").expect_err("bad");
    assert!(matches!(e, TwinError::Model { .. }));
    assert!(e.to_string().contains("nonsense") || e.to_string().to_lowercase().contains("invalid"), "{e}");
    let missing = Model::from_xml_file(std::path::Path::new("no/such/file.xml")).expect_err("missing");
    assert!(missing.to_string().contains("no/such/file.xml"), "{missing}");
}
