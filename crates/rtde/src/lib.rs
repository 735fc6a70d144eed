//! Universal Robots' Real-Time Data Exchange (RTDE, TCP 30004), protocol v2 and v1:
//! a pure codec, a blocking client, a push-fed server that a simulated robot drives, and
//! the URScript program that turns RTDE input registers into `speedj`.
//!
//! # Brief overview
//!
//! * Codec (pure, no I/O): [`PackageType`], the messages of both directions
//!   [`ClientMessage`] / [`ControllerMessage`] (`V v M U O I S P`, v2 and v1 text
//!   messages), the variable table in [`vars`] ([`vars::OutputVariable`],
//!   [`vars::InputVariable`], [`vars::output_type`]), [`Recipe`] (names → [`DataType`]s;
//!   encodes and decodes data packages as [`Value`]s), the streaming [`Framer`] that
//!   splits a byte stream and checks each package's size against what its type or recipe
//!   requires, and [`CodecError`] with its [`CodecErrorKind`] and [`DecodeCounters`].
//! * [`client::RtdeClient`]: connect (v2, fallback v1), controller version,
//!   `setup_outputs` / `setup_inputs` returning [`client::OutputRecipe`] /
//!   [`client::InputRecipe`] (typed `NotFound` / `InUse` errors), `start`, `pause`,
//!   `recv` (data packages and text messages at any time), `send`; timeouts everywhere.
//! * [`server::RtdeServer`]: many clients, a thread pair each; the robot calls
//!   [`server::RtdeServer::publish`] with an [`server::OutputSample`] every control
//!   period and reads [`server::RtdeServer::inputs`] ([`server::InputRegisters`], each
//!   variable stamped with its last write). Bounded drop-oldest queues: a stalled
//!   client never blocks the robot.
//! * [`script`]: the speedj bridge program (approach A: `speedj` from input registers
//!   under `rtde_set_watchdog`), its public register map and command / status codes,
//!   [`script::ScriptEmulator`] reproducing its effect for a simulated robot, and
//!   [`script::upload_script`] (port 30003).
//!
//! Framing: every package is `u16 size | u8 type | payload`, big-endian, `size` counting
//! the 3 header bytes. Test vectors are UR's client library's (`tests/vectors.rs`).
//!
//! # Modules
//!
//! [`codec`], [`vars`], [`client`], [`server`] and [`script`] are public; the rest of the
//! codec is in private modules, their items re-exported here:
//!
//! * `types`: [`DataType`], the RTDE wire types (`DOUBLE`, `VECTOR6D`, …), and [`Value`],
//!   the typed value of one field.
//! * `recipe`: [`Recipe`], the ordered, typed field list a data package is encoded by.
//! * `framer`: [`Framer`], splitting a byte stream into packages ([`Frame`]).
//! * `error`: [`CodecError`], its [`CodecErrorKind`] and the per-kind [`DecodeCounters`].
//!
//! # Deliberately absent
//!
//! * No async runtime: `std::net` with blocking I/O, read/write timeouts and threads.
//! * No other UR interfaces (primary/secondary state streams, dashboard 29999, the
//!   ROS driver's reverse interface); [`script::upload_script`] only sends bytes.
//! * The server models no robot: output values are whatever is published (fields of
//!   the table not in [`server::OutputSample`] stream as zeros); it does not run
//!   URScript (the [`script::ScriptEmulator`] is for the simulated robot to call).
//! * No RTDE `M` "log" semantics beyond storing and forwarding messages; no recipe
//!   limits beyond the guide's 2048-byte name list and the package size limit.

pub mod client;
pub mod codec;
mod error;
mod framer;
mod recipe;
pub mod script;
pub mod server;
mod types;
pub mod vars;

pub use codec::{
    ClientMessage, ControllerMessage, ControllerVersion, MessageLevel, PackageType, ProtocolVersion, RawData,
    SetupSlot, TextMessage, split_package,
};
pub use error::{CodecError, CodecErrorKind, DecodeCounters};
pub use framer::{DEFAULT_MAX_PACKAGE_LEN, Frame, Framer, Sender};
pub use recipe::Recipe;
pub use types::{DataType, Value};
