//! OptiTrack NatNet, client side: a pure decoder and encoder of the UDP protocol, a blocking
//! client on std sockets, and a small server for tests and simulation.
//!
//! # Brief overview
//!
//! - [`decode`] turns one datagram into a [`Message`]; [`decode_frame`],
//!   [`decode_model_definitions`] and [`decode_server_info_packet`] are the typed shortcuts.
//!   The stream's [`Version`] is passed explicitly (it comes from [`ServerInfo::natnet_version`]).
//!   Decoding is pure and never panics: it returns a whole message or a [`DecodeError`], whose
//!   [`DecodeError::kind`] ([`ErrorKind`]) is meant for per-kind counters.
//! - [`encode`] and the `encode_*` functions produce the same datagrams (CONNECT 3.x and 4.x,
//!   REQUEST, REQUEST_MODELDEF, KEEPALIVE, SERVERINFO, MODELDEF, FRAMEOFDATA 3.x/4.x).
//! - [`FrameOfData`] is one mocap frame: [`RigidBody`] poses (position in m, quaternion
//!   `[qx, qy, qz, qw]`, mean error, [`RigidBody::tracking_valid`]), marker sets, labeled
//!   markers, skeletons, assets, force plates, devices and the suffix (timecode, timestamp,
//!   high-resolution camera/transmit ticks, 4.1 [`PrecisionTimestamp`], [`FrameParams`]).
//! - [`ModelDefinitions`] holds the MODELDEF data descriptions; [`ModelDefinitions::rigid_body_names`]
//!   maps the ids in frames to names.
//! - [`client::NatNetClient`] connects (CONNECT → SERVERINFO → REQUEST_MODELDEF → MODELDEF),
//!   then [`client::NatNetClient::recv_frame`] yields frames (multicast or unicast with
//!   keep-alives) and keeps [`client::ClientStats`].
//! - [`server::TestServer`] answers CONNECT and REQUEST_MODELDEF and sends frames, unicast or
//!   multicast, as NatNet 3.x or 4.x: for tests and simulation, not a Motive replacement.
//!
//! # Modules
//!
//! [`client`] and [`server`] are public; the others are private, their items re-exported here.
//!
//! - `message`: the packet header, [`MessageId`], the control messages and the top-level
//!   [`decode`] and [`encode`].
//! - `frame`: FRAMEOFDATA: [`FrameOfData`] and its parts, their decoder and encoder.
//! - `modeldef`: MODELDEF: [`ModelDefinitions`] and the data descriptions, their decoder and
//!   encoder.
//! - `version`: [`Version`] and the layout gates that depend on it.
//! - `wire`: the bounds-checked little-endian reader of a payload and the matching writer.
//! - `error`: [`DecodeError`], [`EncodeError`], [`ErrorKind`] and [`Section`].
//! - `net`: the client's multicast receiver, bound with `SO_REUSEADDR` so that several
//!   NatNet clients on one machine share the data port.
//!
//! # Versions
//!
//! NatNet 3.0 and 3.1 (Motive 2.x), 4.0 (Motive 3.0), 4.1 (Motive 3.1: an `i32` byte count after
//! every frame section count and every description type, which the decoder checks against what it
//! decoded ([`DecodeError::ByteCountMismatch`]); the assets section; precision timestamps) and
//! 4.2/4.3 (frames as 4.1; rigid body descriptions gain a quaternion offset). Layouts follow
//! the NatNet SDK's PacketClient (3.1 and 4.3); the 3.0 decoder is checked against packets recorded from Motive 2.1.
//!
//! # Deliberately absent
//!
//! - NatNet 1.x/2.x (per-rigid-body marker arrays, software latency, f32 timestamps):
//!   [`DecodeError::UnsupportedVersion`].
//! - Bitstream version changes (`"Bitstream,…"` requests), DISCOVERY broadcasts, clock
//!   synchronisation with ECHOREQUEST: the messages decode and encode, but the client does not
//!   drive them.
//! - Any interpretation of frames (coordinate frames, filtering, units beyond the wire's): the
//!   caller converts.
//! - The end-of-data tag's value is not checked (the SDK ignores it); C strings with invalid
//!   UTF-8 are decoded lossily.

pub mod client;
mod error;
mod frame;
mod message;
mod modeldef;
mod net;
pub mod server;
mod version;
mod wire;

pub use error::{DecodeError, EncodeError, ErrorKind, Section};
pub use frame::{
    AnalogData, Asset, FrameOfData, FrameParams, LABELED_MARKER_BYTES, LabeledMarker, MarkerSet, PrecisionTimestamp,
    RIGID_BODY_BYTES, RigidBody, Skeleton,
};
pub use message::{
    CONNECT_V3_BYTES, CONNECT_V4_BYTES, Connect, ConnectionOptions, Message, MessageId, NAME_FIELD_BYTES, Packet,
    SERVER_INFO_BYTES, ServerInfo, decode, decode_frame, decode_header, decode_model_definitions,
    decode_server_info_packet, empty_packet, encode, encode_connect, encode_frame, encode_keepalive,
    encode_model_definitions, encode_request, encode_request_model_definitions, encode_server_info, response_value,
};
pub use modeldef::{
    AssetDescription, AssetMarkerDescription, CameraDescription, DataDescription, DeviceDescription,
    ForcePlateDescription, MarkerSetDescription, ModelDefinitions, RigidBodyDescription, RigidBodyMarkerDescription,
    SkeletonDescription,
};
pub use version::Version;

/// Largest payload (`nDataBytes`) accepted or produced: NatNet SDK 4.3's `MAX_PACKETSIZE`.
pub const MAX_PAYLOAD: usize = 65503;
/// Default server command port.
pub const DEFAULT_COMMAND_PORT: u16 = 1510;
/// Default data (frame) port.
pub const DEFAULT_DATA_PORT: u16 = 1511;
/// Default multicast group.
pub const DEFAULT_MULTICAST_GROUP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(239, 255, 42, 99);
