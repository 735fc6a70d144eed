//! The MuJoCo digital twin. MuJoCo stays inside this crate: no other crate of the
//! workspace depends on mujoco-rs.
//!
//! - [`check_mujoco`], [`Model`], [`Scene`]: the linked MuJoCo, MJCF loading and the
//!   cell scene built into the binary;
//! - [`plant`]: the simulated robot (a separate MuJoCo instance with latency, noise and
//!   model mismatch) that offline runs use instead of the real UR10e;
//! - [`predictor`]: the prediction module (rollouts of the live CBF-QP, contacts,
//!   verified relaxed alternatives), [`scenario`] its input files;
//! - [`twin_node`]: the twin kept in sync from the bus, answering prediction requests;
//! - [`render`]: pictures of the cell and of a prediction, MuJoCo's renderer headless
//!   through EGL.
//!
//! The simulated robot's node (`hrc-sim`) and the job scenarios (`hrc-cell`) build on
//! this crate; they are not part of it.

pub mod plant;
pub mod predictor;
pub mod render;
pub mod scenario;
pub mod twin_node;

use std::path::{Path, PathBuf};

use mujoco_rs::prelude::*;

pub use plant::{Plant, PlantConfig, PlantState, RobotDynamics};

/// The MuJoCo version this crate is built for.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// Errors of the twin.
#[derive(Debug)]
#[non_exhaustive]
pub enum TwinError {
    /// The MuJoCo library loaded at run time is not the one this crate was built for.
    WrongMujoco {
        /// The version the library reports.
        found: String,
    },
    /// A name the code relies on is not in the model.
    MissingName {
        /// What kind of element.
        kind: String,
        /// The name.
        name: String,
    },
    /// A configuration value is out of range.
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The cell configuration does not fit the scene (the field is named).
    Configuration(hrc_config::ConfigError),
    /// The bus failed.
    Bus(hrc_bus::BusError),
    /// The CBF controller could not be built.
    Cbf(hrc_cbf::controller::BuildError),
    /// MuJoCo rejected a model.
    Model {
        /// The file, or `<string>`.
        source_name: String,
        /// MuJoCo's message.
        message: String,
    },
}

impl std::fmt::Display for TwinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TwinError::WrongMujoco { found } => {
                write!(f, "MuJoCo {found} is loaded, but this build needs {MUJOCO_VERSION}")
            }
            TwinError::Model { source_name, message } => write!(f, "cannot load {source_name}: {message}"),
            TwinError::Bus(e) => write!(f, "bus: {e}"),
            TwinError::Configuration(e) => write!(f, "{e}"),
            TwinError::Cbf(e) => write!(f, "CBF-QP: {e}"),
            TwinError::MissingName { kind, name } => write!(f, "the model has no {kind} named {name:?}"),
            TwinError::Config { field, value } => write!(f, "{field} = {value} is out of range"),
        }
    }
}

impl std::error::Error for TwinError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TwinError::Bus(e) => Some(e),
            TwinError::Cbf(e) => Some(e),
            _ => None,
        }
    }
}

/// The cell's MJCF files, built into every binary so that an installed `hrc` needs no
/// source tree: (file name, contents), the first one the scene that includes the others.
const SHIPPED_SCENE: [(&str, &str); 2] = [
    ("scene.xml", include_str!("../../../models/mjcf/scene.xml")),
    ("ur10e.xml", include_str!("../../../models/mjcf/ur10e.xml")),
];

/// Where the MuJoCo scene of the twin and the simulated robot comes from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Scene {
    /// The paper's cell as shipped (`models/mjcf/scene.xml` and the UR10e it includes),
    /// built into the binary.
    #[default]
    Shipped,
    /// An MJCF file; relative includes and assets resolve from its directory.
    File(PathBuf),
}

impl Scene {
    /// The file when one is given, else the shipped scene.
    pub fn file_or_shipped(path: Option<PathBuf>) -> Scene {
        path.map_or(Scene::Shipped, Scene::File)
    }

    /// Compiles the scene.
    pub(crate) fn compile(&self) -> Result<MjModel, TwinError> {
        check_mujoco()?;
        let failed = |message: String| TwinError::Model { source_name: self.to_string(), message };
        match self {
            Scene::File(path) => MjModel::from_xml(path).map_err(|e| failed(e.to_string())),
            Scene::Shipped => {
                let mut vfs = mujoco_rs::wrappers::mj_auxiliary::MjVfs::new();
                for (name, text) in SHIPPED_SCENE {
                    vfs.add_from_buffer(name, text.as_bytes()).map_err(|e| failed(e.to_string()))?;
                }
                MjModel::from_xml_vfs(SHIPPED_SCENE[0].0, &vfs).map_err(|e| failed(e.to_string()))
            }
        }
    }
}

impl std::fmt::Display for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scene::Shipped => f.write_str("models/mjcf/scene.xml (built in)"),
            Scene::File(path) => write!(f, "{}", path.display()),
        }
    }
}

/// The version of the MuJoCo library loaded at run time.
pub fn loaded_mujoco_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}

/// Fails unless the loaded MuJoCo is [`MUJOCO_VERSION`].
pub fn check_mujoco() -> Result<(), TwinError> {
    let found = loaded_mujoco_version();
    if found == MUJOCO_VERSION { Ok(()) } else { Err(TwinError::WrongMujoco { found }) }
}

/// A compiled MuJoCo model, immutable once loaded.
pub struct Model {
    inner: MjModel,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let m = self.inner.ffi();
        f.debug_struct("Model")
            .field("nq", &m.nq)
            .field("nv", &m.nv)
            .field("nu", &m.nu)
            .field("nbody", &m.nbody)
            .finish()
    }
}

impl Model {
    /// Compiles an MJCF document.
    pub fn from_xml_str(xml: &str) -> Result<Model, TwinError> {
        check_mujoco()?;
        MjModel::from_xml_string(xml)
            .map(|inner| Model { inner })
            .map_err(|e| TwinError::Model { source_name: "<string>".into(), message: e.to_string() })
    }

    /// Compiles an MJCF file (relative includes and assets resolve from its directory).
    pub fn from_xml_file(path: &Path) -> Result<Model, TwinError> {
        check_mujoco()?;
        MjModel::from_xml(path)
            .map(|inner| Model { inner })
            .map_err(|e| TwinError::Model { source_name: path.display().to_string(), message: e.to_string() })
    }

    /// Number of position coordinates.
    pub fn nq(&self) -> usize {
        usize::try_from(self.inner.ffi().nq).unwrap_or(0)
    }

    /// Simulation time step, s.
    pub fn timestep_s(&self) -> f64 {
        self.inner.ffi().opt.timestep
    }

    /// Steps a fresh simulation of this model `steps` times and returns its time, s.
    pub fn simulate_from_rest(&self, steps: usize) -> f64 {
        let mut data = MjData::new(&self.inner);
        for _ in 0..steps {
            data.step();
        }
        data.time()
    }
}

/// Physics steps of `timestep_s` in one control period `period_s`; an error unless the
/// period is a whole multiple (≥ 1) of the time step.
pub(crate) fn substeps(period_s: f64, timestep_s: f64) -> Result<usize, TwinError> {
    let n = (period_s / timestep_s).round();
    if !(period_s.is_finite() && timestep_s > 0.0 && (1.0..=1000.0).contains(&n))
        || (n * timestep_s - period_s).abs() > 1e-9 * period_s.max(1e-3)
    {
        return Err(TwinError::Config {
            field: "control period / MJCF timestep (must be a whole multiple)",
            value: period_s,
        });
    }
    Ok(n as usize)
}
