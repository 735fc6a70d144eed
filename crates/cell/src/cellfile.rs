//! The cell file (`hrc up --cell FILE`): which nodes run in this process, where the
//! robot and the capture system are, the bus, the calibration and the voice settings —
//! the alternative to flags on a real cell. `config/cell-ur10e.toml` is an example.
//!
//! Like the cell configuration it refuses to guess: unknown fields and node names are
//! errors, a node that needs an address gets one or start-up stops, and every error
//! names its field. Relative paths are relative to the file's directory.

use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};

use hrc_node::NodeKind;
use serde::Deserialize;

/// A parsed and checked cell file.
#[derive(Debug, Clone, PartialEq)]
pub struct CellFile {
    /// The nodes this process runs.
    pub nodes: Vec<NodeKind>,
    /// `[bus]`.
    pub bus: BusSection,
    /// `[cell]`, paths resolved.
    pub cell: CellSection,
    /// `[robot]` (required with `bridge-ur`).
    pub robot: Option<RobotSection>,
    /// `[mocap]` (required with `bridge-natnet`), paths resolved.
    pub mocap: Option<MocapSection>,
    /// `[voice]` (required with `voice`), paths resolved.
    pub voice: Option<VoiceSection>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    nodes: Vec<String>,
    #[serde(default)]
    bus: BusSection,
    #[serde(default)]
    cell: CellSection,
    robot: Option<RobotSection>,
    mocap: Option<MocapSection>,
    voice: Option<VoiceSection>,
}

/// `[bus]`: the LCM provider and the cell key.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSection {
    /// LCM URL (default: liblcm's).
    pub url: Option<String>,
    /// The cell key file (else `--key` or `HRC_KEY_FILE`).
    pub key: Option<PathBuf>,
}

/// `[cell]`: the configuration, the job and the mode.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellSection {
    /// The cell configuration (default: the embedded `config/cell.toml`).
    pub config: Option<PathBuf>,
    /// The job scenario (default: the embedded paper job).
    pub job: Option<PathBuf>,
    /// `"bidirectional"` or `"one-way"` (default: the job's).
    pub mode: Option<String>,
    /// The MuJoCo scene of the twin (default: the shipped one).
    pub scene: Option<PathBuf>,
    /// The robot's calibration fitted to a log (`hrc calibrate --out`; default: the
    /// scene's nominal model): the twin's model, the controller's command latency.
    pub calibration: Option<PathBuf>,
}

/// `[robot]`: the UR10e's controller.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Its address.
    pub host: String,
    /// RTDE port (default 30004).
    #[serde(default = "rtde_port")]
    pub rtde_port: u16,
    /// Where the program is uploaded (default 30003).
    #[serde(default = "script_port")]
    pub script_port: u16,
    /// Upload the program (default true; false: it is started on the teach pendant).
    #[serde(default = "yes")]
    pub upload: bool,
}

fn rtde_port() -> u16 {
    30004
}
fn script_port() -> u16 {
    30003
}
fn yes() -> bool {
    true
}

/// `[mocap]`: OptiTrack Motive.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapSection {
    /// Motive's address.
    pub server: Ipv4Addr,
    /// This machine's address facing Motive.
    pub local: Ipv4Addr,
    /// `"follow"` (as Motive says), `"unicast"` or `"multicast"` (default follow).
    #[serde(default = "follow")]
    pub transport: String,
    /// Motive's command port (default 1510).
    #[serde(default = "command_port")]
    pub command_port: u16,
    /// The data port (default 1511).
    #[serde(default = "data_port")]
    pub data_port: u16,
    /// Multicast group (with `transport = "multicast"`; default 239.255.42.99).
    #[serde(default = "group")]
    pub multicast_group: Ipv4Addr,
    /// Capture frame to world and Motive names to scene names.
    pub calibration: Option<PathBuf>,
}

fn follow() -> String {
    "follow".into()
}
fn command_port() -> u16 {
    1510
}
fn data_port() -> u16 {
    1511
}
fn group() -> Ipv4Addr {
    Ipv4Addr::new(239, 255, 42, 99)
}

/// `[voice]`: the skill endpoint and speech.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoiceSection {
    /// Where the endpoint listens.
    pub listen: SocketAddr,
    /// Skill ids accepted.
    #[serde(default)]
    pub skill_id: Vec<String>,
    /// Trusted roots for Alexa's chains (default: the system's).
    pub trust_roots: Option<PathBuf>,
    /// TLS certificate chain (with `tls_key`).
    pub tls_cert: Option<PathBuf>,
    /// TLS key.
    pub tls_key: Option<PathBuf>,
    /// `"console"`, `"espeak"`, `"home-assistant"` or `"none"` (default console).
    #[serde(default = "console")]
    pub speech: String,
    /// Home Assistant's address.
    pub ha_url: Option<String>,
    /// Home Assistant's notify service.
    pub ha_service: Option<String>,
    /// Its target entities.
    #[serde(default)]
    pub ha_target: Vec<String>,
}

fn console() -> String {
    "console".into()
}

/// A cell file that cannot be used, with the field's path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellFileError {
    /// The file.
    pub origin: String,
    /// Dotted path of the field (`robot.host`), or empty for the whole file.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for CellFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.origin, self.message)
        } else {
            write!(f, "{}: {}: {}", self.origin, self.field, self.message)
        }
    }
}

impl std::error::Error for CellFileError {}

/// The node names a cell file may list.
pub const CELL_FILE_NODES: [NodeKind; 6] =
    [NodeKind::Sim, NodeKind::BridgeUr, NodeKind::BridgeNatnet, NodeKind::Controller, NodeKind::Twin, NodeKind::Voice];

impl CellFile {
    /// Reads and checks the cell file at `path`.
    pub fn read(path: &Path) -> Result<CellFile, CellFileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CellFileError {
            origin: origin.clone(),
            field: String::new(),
            message: e.to_string(),
        })?;
        CellFile::from_toml(&text, &origin, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses and checks a cell file; relative paths are taken from `dir`.
    pub fn from_toml(text: &str, origin: &str, dir: &Path) -> Result<CellFile, CellFileError> {
        let err = |field: &str, message: String| CellFileError {
            origin: origin.to_owned(),
            field: field.to_owned(),
            message,
        };
        let raw: Raw = toml::from_str(text).map_err(|e| {
            let why = hrc_config::FileKind::mismatch(text, hrc_config::FileKind::CellFile);
            err("", why.unwrap_or_else(|| e.to_string().trim_end().to_owned()))
        })?;
        let mut nodes = Vec::new();
        for (i, name) in raw.nodes.iter().enumerate() {
            let kind = NodeKind::from_name(name).filter(|k| CELL_FILE_NODES.contains(k)).ok_or_else(|| {
                let known: Vec<&str> = CELL_FILE_NODES.iter().map(|k| k.name()).collect();
                err(&format!("nodes[{i}]"), format!("unknown node {name:?} (known: {})", known.join(", ")))
            })?;
            if nodes.contains(&kind) {
                return Err(err(&format!("nodes[{i}]"), format!("{name} is listed twice")));
            }
            nodes.push(kind);
        }
        if nodes.is_empty() {
            return Err(err("nodes", "lists no node to run".into()));
        }
        if nodes.contains(&NodeKind::Sim) && nodes.contains(&NodeKind::BridgeUr) {
            return Err(err("nodes", "sim and bridge-ur both drive the robot; list one of them".into()));
        }
        let resolve = |p: &Option<PathBuf>| p.as_ref().map(|p| if p.is_absolute() { p.clone() } else { dir.join(p) });
        let cell = CellSection {
            config: resolve(&raw.cell.config),
            job: resolve(&raw.cell.job),
            scene: resolve(&raw.cell.scene),
            calibration: resolve(&raw.cell.calibration),
            mode: raw.cell.mode.clone(),
        };
        if let Some(m) = &cell.mode
            && m != "bidirectional"
            && m != "one-way"
        {
            return Err(err("cell.mode", format!("{m:?} is neither \"bidirectional\" nor \"one-way\"")));
        }
        let bus = BusSection { url: raw.bus.url.clone(), key: resolve(&raw.bus.key) };
        if let Some(u) = &bus.url
            && !(u.starts_with("udpm://") || u.starts_with("memq://") || u.starts_with("file://"))
        {
            return Err(err("bus.url", format!("{u:?} is not an LCM provider URL (udpm://, memq:// or file://)")));
        }
        let robot = raw.robot;
        if nodes.contains(&NodeKind::BridgeUr) {
            let r = robot.as_ref().ok_or_else(|| err("robot", "missing: bridge-ur needs [robot] host".into()))?;
            if r.host.trim().is_empty() {
                return Err(err("robot.host", "is empty: give the robot's address".into()));
            }
            if r.host.contains(':') && !r.host.starts_with('[') {
                return Err(err("robot.host", format!("{:?}: the address only; the port is rtde_port", r.host)));
            }
            for (field, port) in [("robot.rtde_port", r.rtde_port), ("robot.script_port", r.script_port)] {
                if port == 0 {
                    return Err(err(field, "must not be 0".into()));
                }
            }
        }
        let mocap = raw.mocap.map(|m| MocapSection { calibration: resolve(&m.calibration), ..m });
        if nodes.contains(&NodeKind::BridgeNatnet) {
            let m = mocap
                .as_ref()
                .ok_or_else(|| err("mocap", "missing: bridge-natnet needs [mocap] server and local".into()))?;
            if !["follow", "unicast", "multicast"].contains(&m.transport.as_str()) {
                return Err(err("mocap.transport", format!("{:?} is not follow, unicast or multicast", m.transport)));
            }
            if m.transport == "multicast" && !m.multicast_group.is_multicast() {
                return Err(err("mocap.multicast_group", format!("{} is not a multicast address", m.multicast_group)));
            }
            for (field, port) in [("mocap.command_port", m.command_port), ("mocap.data_port", m.data_port)] {
                if port == 0 {
                    return Err(err(field, "must not be 0".into()));
                }
            }
        }
        let voice = raw.voice.map(|v| VoiceSection {
            trust_roots: resolve(&v.trust_roots),
            tls_cert: resolve(&v.tls_cert),
            tls_key: resolve(&v.tls_key),
            ..v
        });
        if nodes.contains(&NodeKind::Voice) {
            let v = voice.as_ref().ok_or_else(|| err("voice", "missing: voice needs [voice] listen".into()))?;
            if !["console", "espeak", "home-assistant", "none"].contains(&v.speech.as_str()) {
                return Err(err(
                    "voice.speech",
                    format!("{:?} is not console, espeak, home-assistant or none", v.speech),
                ));
            }
            if v.tls_cert.is_some() != v.tls_key.is_some() {
                return Err(err("voice.tls_key", "give both tls_cert and tls_key, or neither".into()));
            }
        }
        Ok(CellFile { nodes, bus, cell, robot, mocap, voice })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
nodes = ["bridge-ur", "bridge-natnet", "controller", "twin", "voice"]
[bus]
url = "udpm://239.255.76.67:7667?ttl=1"
key = "cell.key"
[robot]
host = "192.168.1.10"
[mocap]
server = "192.168.1.20"
local = "192.168.1.5"
calibration = "motive.toml"
[voice]
listen = "0.0.0.0:8443"
skill_id = ["amzn1.ask.skill.x"]
"#;

    fn parse(text: &str) -> Result<CellFile, CellFileError> {
        CellFile::from_toml(text, "cell.toml", Path::new("/etc/hrc"))
    }

    #[test]
    fn a_good_file_parses_with_defaults_and_resolved_paths() {
        let c = parse(GOOD).expect("valid");
        assert_eq!(c.nodes.len(), 5);
        assert_eq!(c.robot.as_ref().map(|r| (r.rtde_port, r.script_port, r.upload)), Some((30004, 30003, true)));
        assert_eq!(c.bus.key, Some(PathBuf::from("/etc/hrc/cell.key")));
        assert_eq!(c.mocap.as_ref().and_then(|m| m.calibration.clone()), Some(PathBuf::from("/etc/hrc/motive.toml")));
        assert_eq!(c.voice.as_ref().map(|v| v.speech.as_str()), Some("console"));
        assert_eq!(c.cell.calibration, None);
        let c = parse(&GOOD.replace("[bus]", "[cell]\ncalibration = \"twin.toml\"\n[bus]")).expect("valid");
        assert_eq!(c.cell.calibration, Some(PathBuf::from("/etc/hrc/twin.toml")));
    }

    #[test]
    fn an_unknown_node_a_missing_address_or_a_bad_value_names_its_field() {
        for (from, to, field) in [
            ("\"twin\", \"voice\"]", "\"twin\", \"voice\", \"bridge-kuka\"]", "nodes[5]"),
            ("host = \"192.168.1.10\"", "host = \"\"", "robot.host"),
            ("host = \"192.168.1.10\"", "host = \"192.168.1.10:30004\"", "robot.host"),
            ("[robot]\nhost = \"192.168.1.10\"", "", "robot"),
            (
                "calibration = \"motive.toml\"",
                "calibration = \"motive.toml\"\ntransport = \"broadcast\"",
                "mocap.transport",
            ),
            ("url = \"udpm://239.255.76.67:7667?ttl=1\"", "url = \"tcp://x\"", "bus.url"),
            ("listen = \"0.0.0.0:8443\"", "listen = \"0.0.0.0:8443\"\nspeech = \"loud\"", "voice.speech"),
            ("[bus]", "[cell]\nmode = \"sideways\"\n[bus]", "cell.mode"),
        ] {
            let text = GOOD.replace(from, to);
            assert_ne!(text, GOOD, "{from}");
            let e = parse(&text).expect_err(to);
            assert_eq!(e.field, field, "{e}");
        }
        let e = parse(&GOOD.replace("listen = \"0.0.0.0:8443\"", "listen = \"nowhere\"")).expect_err("bad address");
        assert!(e.to_string().contains("listen"), "{e}");
        let e = parse(&GOOD.replace("[robot]", "[robot]\nspeed = 3")).expect_err("unknown field");
        assert!(e.to_string().contains("speed"), "{e}");
    }
}

#[cfg(test)]
mod example {
    use super::*;

    #[test]
    fn the_example_in_config_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/cell-ur10e.toml");
        let c = CellFile::read(&path).expect("the shipped example is valid");
        assert_eq!(
            c.nodes,
            vec![NodeKind::BridgeUr, NodeKind::BridgeNatnet, NodeKind::Controller, NodeKind::Twin, NodeKind::Voice]
        );
        assert_eq!(c.robot.map(|r| r.host), Some("192.168.1.10".to_owned()));
    }
}
