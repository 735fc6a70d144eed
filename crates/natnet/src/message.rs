//! The packet header, the message ids, the control messages and the top-level decode/encode.

use std::net::Ipv4Addr;

use crate::MAX_PAYLOAD;
use crate::error::{DecodeError, EncodeError, Section};
use crate::frame::{FrameOfData, decode_frame_payload, encode_frame_into};
use crate::modeldef::{ModelDefinitions, decode_model_definitions_payload, encode_model_definitions_into};
use crate::version::Version;
use crate::wire::{Reader, Writer};

/// Width of the name field in CONNECT, DISCOVERY and SERVERINFO (`char name[256]`).
pub const NAME_FIELD_BYTES: usize = 256;
/// SERVERINFO payload size for NatNet 3.0+ servers.
pub const SERVER_INFO_BYTES: usize = NAME_FIELD_BYTES + 4 + 4 + 8 + 2 + 1 + 4;
/// CONNECT payload size, 3.x form (`sSender`).
pub const CONNECT_V3_BYTES: usize = NAME_FIELD_BYTES + 4 + 4;
/// CONNECT payload size, 4.x form (`sSender` + `sConnectionOptions`).
pub const CONNECT_V4_BYTES: usize = CONNECT_V3_BYTES + 1 + 4;

/// NatNet message ids (NatNet SDK 3.1 and 4.3 `NatNetTypes.h`: the same ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u16)]
pub enum MessageId {
    /// 0: client asks to connect.
    Connect = 0,
    /// 1: server describes itself (reply to CONNECT or DISCOVERY).
    ServerInfo = 1,
    /// 2: a command string.
    Request = 2,
    /// 3: reply to a REQUEST.
    Response = 3,
    /// 4: client asks for the data descriptions.
    RequestModelDef = 4,
    /// 5: the data descriptions.
    ModelDef = 5,
    /// 6: client asks for one frame.
    RequestFrameOfData = 6,
    /// 7: one frame of mocap data.
    FrameOfData = 7,
    /// 8: a text message.
    MessageString = 8,
    /// 9: client disconnects.
    Disconnect = 9,
    /// 10: unicast client is alive.
    KeepAlive = 10,
    /// 11: server dropped the client for silence.
    DisconnectByTimeout = 11,
    /// 12: clock-sync probe.
    EchoRequest = 12,
    /// 13: clock-sync reply.
    EchoResponse = 13,
    /// 14: broadcast server discovery.
    Discovery = 14,
    /// 100: the server did not understand a request.
    UnrecognizedRequest = 100,
}

impl MessageId {
    /// The id for a wire value.
    pub fn from_u16(id: u16) -> Option<MessageId> {
        Some(match id {
            0 => MessageId::Connect,
            1 => MessageId::ServerInfo,
            2 => MessageId::Request,
            3 => MessageId::Response,
            4 => MessageId::RequestModelDef,
            5 => MessageId::ModelDef,
            6 => MessageId::RequestFrameOfData,
            7 => MessageId::FrameOfData,
            8 => MessageId::MessageString,
            9 => MessageId::Disconnect,
            10 => MessageId::KeepAlive,
            11 => MessageId::DisconnectByTimeout,
            12 => MessageId::EchoRequest,
            13 => MessageId::EchoResponse,
            14 => MessageId::Discovery,
            100 => MessageId::UnrecognizedRequest,
            _ => return None,
        })
    }

    /// The wire value.
    pub fn as_u16(self) -> u16 {
        self as u16
    }
}

/// A checked packet header and its payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packet<'a> {
    /// The message id.
    pub id: MessageId,
    /// The payload (exactly `nDataBytes` long).
    pub payload: &'a [u8],
}

/// Checks the 4-byte header of one datagram: the id is known, `nDataBytes` equals the bytes that
/// follow, and neither exceeds [`MAX_PAYLOAD`].
pub fn decode_header(packet: &[u8]) -> Result<Packet<'_>, DecodeError> {
    let Some((header, payload)) = packet.split_first_chunk::<4>() else {
        return Err(DecodeError::Truncated { section: Section::Header, offset: 0, needed: 4 });
    };
    let raw_id = u16::from_le_bytes([header[0], header[1]]);
    let declared = usize::from(u16::from_le_bytes([header[2], header[3]]));
    if declared > MAX_PAYLOAD || payload.len() > MAX_PAYLOAD {
        return Err(DecodeError::Oversized { size: declared.max(payload.len()) });
    }
    if declared > payload.len() {
        return Err(DecodeError::Truncated {
            section: Section::Header,
            offset: payload.len(),
            needed: declared - payload.len(),
        });
    }
    if declared < payload.len() {
        return Err(DecodeError::TrailingBytes { section: Section::Header, count: payload.len() - declared });
    }
    let id = MessageId::from_u16(raw_id).ok_or(DecodeError::UnknownMessage { id: raw_id })?;
    Ok(Packet { id, payload })
}

/// CONNECT (0) and DISCOVERY (14): who the client is and, in the 4.x form, its options.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Connect {
    /// Client application name (at most 255 bytes).
    pub name: String,
    /// Client application version.
    pub app_version: Version,
    /// Client NatNet library version.
    pub natnet_version: Version,
    /// 4.x connection options; `None` sends the 264-byte 3.x form.
    pub options: Option<ConnectionOptions>,
}

/// The 4.x connection options (`sConnectionOptions`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConnectionOptions {
    /// Only stream the data the client subscribed to.
    pub subscribed_data_only: bool,
    /// Requested bitstream version; all zeros = the server's newest.
    pub bitstream_version: Version,
}

/// SERVERINFO (1), NatNet 3.0+ form (279 bytes).
#[derive(Debug, Clone, PartialEq)]
pub struct ServerInfo {
    /// Server application name ("Motive").
    pub app_name: String,
    /// Server application version.
    pub app_version: Version,
    /// The NatNet version the server streams: pass it to the frame and MODELDEF decoders.
    pub natnet_version: Version,
    /// Frequency of the frame timestamps' tick clock (Hz).
    pub high_res_clock_frequency: u64,
    /// Port the server sends frames to (multicast).
    pub data_port: u16,
    /// Whether frames are multicast (else unicast to each client's command socket).
    pub multicast: bool,
    /// Multicast group of the frames.
    pub multicast_group: Ipv4Addr,
}

/// One decoded NatNet message.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Message {
    /// CONNECT.
    Connect(Connect),
    /// SERVERINFO.
    ServerInfo(ServerInfo),
    /// REQUEST: a command string.
    Request(String),
    /// RESPONSE: raw bytes (a 4-byte value or a string; see [`response_value`]).
    Response(Vec<u8>),
    /// REQUEST_MODELDEF.
    RequestModelDef,
    /// MODELDEF.
    ModelDef(ModelDefinitions),
    /// REQUEST_FRAMEOFDATA.
    RequestFrameOfData,
    /// FRAMEOFDATA (boxed: it is far larger than the other variants).
    FrameOfData(Box<FrameOfData>),
    /// MESSAGESTRING.
    MessageString(String),
    /// DISCONNECT.
    Disconnect,
    /// KEEPALIVE.
    KeepAlive,
    /// DISCONNECTBYTIMEOUT.
    DisconnectByTimeout,
    /// ECHOREQUEST: the client's timestamp.
    EchoRequest {
        /// Client timestamp, echoed back.
        client_timestamp: u64,
    },
    /// ECHORESPONSE.
    EchoResponse {
        /// The client timestamp from the request.
        client_timestamp: u64,
        /// Server clock ticks when answering.
        server_timestamp: u64,
    },
    /// DISCOVERY (same payload as CONNECT).
    Discovery(Connect),
    /// UNRECOGNIZED_REQUEST: raw payload (normally empty).
    UnrecognizedRequest(Vec<u8>),
}

impl Message {
    /// The message's id.
    pub fn id(&self) -> MessageId {
        match self {
            Message::Connect(_) => MessageId::Connect,
            Message::ServerInfo(_) => MessageId::ServerInfo,
            Message::Request(_) => MessageId::Request,
            Message::Response(_) => MessageId::Response,
            Message::RequestModelDef => MessageId::RequestModelDef,
            Message::ModelDef(_) => MessageId::ModelDef,
            Message::RequestFrameOfData => MessageId::RequestFrameOfData,
            Message::FrameOfData(_) => MessageId::FrameOfData,
            Message::MessageString(_) => MessageId::MessageString,
            Message::Disconnect => MessageId::Disconnect,
            Message::KeepAlive => MessageId::KeepAlive,
            Message::DisconnectByTimeout => MessageId::DisconnectByTimeout,
            Message::EchoRequest { .. } => MessageId::EchoRequest,
            Message::EchoResponse { .. } => MessageId::EchoResponse,
            Message::Discovery(_) => MessageId::Discovery,
            Message::UnrecognizedRequest(_) => MessageId::UnrecognizedRequest,
        }
    }
}

/// A RESPONSE's 4-byte value as `i32` and `f32` (e.g. `FrameRate` → 120.0), if it is 4 bytes.
pub fn response_value(payload: &[u8]) -> Option<(i32, f32)> {
    let bytes: [u8; 4] = payload.try_into().ok()?;
    Some((i32::from_le_bytes(bytes), f32::from_le_bytes(bytes)))
}

/// CONNECT/DISCOVERY payloads differ between clients, so this is lenient: the SDK's 264-byte
/// `sSender`, the 4.x form with options (PacketClient sends 273 bytes, the Python sample 271),
/// or a short payload such as PyPI `natnet`'s `"Ping\0"` (name only, versions zero). Bytes after
/// the options are ignored.
fn decode_connect(payload: &[u8]) -> Result<Connect, DecodeError> {
    let r = &mut Reader::new(payload, Section::Connect);
    if payload.len() < CONNECT_V3_BYTES {
        let end = payload.iter().position(|&b| b == 0).unwrap_or(payload.len());
        return Ok(Connect { name: String::from_utf8_lossy(&payload[..end]).into_owned(), ..Connect::default() });
    }
    let name = r.fixed_string(NAME_FIELD_BYTES)?;
    let app_version = r.version()?;
    let natnet_version = r.version()?;
    let options = if r.remaining() >= 5 {
        Some(ConnectionOptions { subscribed_data_only: r.u8()? != 0, bitstream_version: r.version()? })
    } else {
        None
    };
    Ok(Connect { name, app_version, natnet_version, options })
}

fn decode_server_info(payload: &[u8]) -> Result<ServerInfo, DecodeError> {
    let r = &mut Reader::new(payload, Section::ServerInfo);
    let info = ServerInfo {
        app_name: r.fixed_string(NAME_FIELD_BYTES)?,
        app_version: r.version()?,
        natnet_version: r.version()?,
        high_res_clock_frequency: r.u64()?,
        data_port: r.u16()?,
        multicast: r.u8()? != 0,
        multicast_group: {
            let b = r.take(4)?;
            Ipv4Addr::new(b[0], b[1], b[2], b[3])
        },
    };
    r.finish()?;
    Ok(info)
}

/// A NUL-terminated string filling the payload exactly.
fn decode_string(payload: &[u8], section: Section) -> Result<String, DecodeError> {
    let r = &mut Reader::new(payload, section);
    let s = r.cstring()?;
    r.finish()?;
    Ok(s)
}

/// Decodes one datagram. `version` is the stream's NatNet version (from [`ServerInfo`]); only
/// MODELDEF and FRAMEOFDATA depend on it.
///
/// Messages without content (REQUEST_MODELDEF, KEEPALIVE, …) accept any payload, because
/// clients differ (PyPI `natnet` sends a lone NUL).
pub fn decode(packet: &[u8], version: Version) -> Result<Message, DecodeError> {
    let Packet { id, payload } = decode_header(packet)?;
    Ok(match id {
        MessageId::Connect => Message::Connect(decode_connect(payload)?),
        MessageId::Discovery => Message::Discovery(decode_connect(payload)?),
        MessageId::ServerInfo => Message::ServerInfo(decode_server_info(payload)?),
        MessageId::Request => Message::Request(decode_string(payload, Section::Request)?),
        MessageId::Response => Message::Response(payload.to_vec()),
        MessageId::RequestModelDef => Message::RequestModelDef,
        MessageId::ModelDef => Message::ModelDef(decode_model_definitions_payload(payload, version)?),
        MessageId::RequestFrameOfData => Message::RequestFrameOfData,
        MessageId::FrameOfData => Message::FrameOfData(Box::new(decode_frame_payload(payload, version)?)),
        MessageId::MessageString => Message::MessageString(decode_string(payload, Section::MessageString)?),
        MessageId::Disconnect => Message::Disconnect,
        MessageId::KeepAlive => Message::KeepAlive,
        MessageId::DisconnectByTimeout => Message::DisconnectByTimeout,
        MessageId::EchoRequest => {
            let r = &mut Reader::new(payload, Section::Echo);
            let client_timestamp = r.u64()?;
            r.finish()?;
            Message::EchoRequest { client_timestamp }
        }
        MessageId::EchoResponse => {
            let r = &mut Reader::new(payload, Section::Echo);
            let client_timestamp = r.u64()?;
            let server_timestamp = r.u64()?;
            r.finish()?;
            Message::EchoResponse { client_timestamp, server_timestamp }
        }
        MessageId::UnrecognizedRequest => Message::UnrecognizedRequest(payload.to_vec()),
    })
}

fn expect(packet: &[u8], expected: MessageId) -> Result<&[u8], DecodeError> {
    let p = decode_header(packet)?;
    if p.id != expected {
        return Err(DecodeError::UnexpectedMessage { expected, found: p.id });
    }
    Ok(p.payload)
}

/// Decodes a FRAMEOFDATA datagram of the given version.
pub fn decode_frame(packet: &[u8], version: Version) -> Result<FrameOfData, DecodeError> {
    decode_frame_payload(expect(packet, MessageId::FrameOfData)?, version)
}

/// Decodes a MODELDEF datagram of the given version.
pub fn decode_model_definitions(packet: &[u8], version: Version) -> Result<ModelDefinitions, DecodeError> {
    decode_model_definitions_payload(expect(packet, MessageId::ModelDef)?, version)
}

/// Decodes a SERVERINFO datagram.
pub fn decode_server_info_packet(packet: &[u8]) -> Result<ServerInfo, DecodeError> {
    decode_server_info(expect(packet, MessageId::ServerInfo)?)
}

fn write_connect(w: &mut Writer, c: &Connect) -> Result<(), EncodeError> {
    w.fixed_string("connect name", &c.name, NAME_FIELD_BYTES)?;
    w.version(c.app_version);
    w.version(c.natnet_version);
    if let Some(o) = c.options {
        w.u8(u8::from(o.subscribed_data_only));
        w.version(o.bitstream_version);
    }
    Ok(())
}

/// Encodes a message as one datagram (header included). `version` matters only for MODELDEF
/// and FRAMEOFDATA.
pub fn encode(message: &Message, version: Version) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::new(message.id().as_u16());
    match message {
        Message::Connect(c) | Message::Discovery(c) => write_connect(&mut w, c)?,
        Message::ServerInfo(s) => {
            w.fixed_string("server name", &s.app_name, NAME_FIELD_BYTES)?;
            w.version(s.app_version);
            w.version(s.natnet_version);
            w.u64(s.high_res_clock_frequency);
            w.u16(s.data_port);
            w.u8(u8::from(s.multicast));
            w.bytes(&s.multicast_group.octets());
        }
        Message::Request(s) => w.cstring("request", s)?,
        Message::MessageString(s) => w.cstring("message string", s)?,
        Message::Response(bytes) | Message::UnrecognizedRequest(bytes) => w.bytes(bytes),
        Message::RequestModelDef
        | Message::RequestFrameOfData
        | Message::Disconnect
        | Message::KeepAlive
        | Message::DisconnectByTimeout => {}
        Message::ModelDef(defs) => encode_model_definitions_into(&mut w, defs, version)?,
        Message::FrameOfData(frame) => encode_frame_into(&mut w, frame, version)?,
        Message::EchoRequest { client_timestamp } => w.u64(*client_timestamp),
        Message::EchoResponse { client_timestamp, server_timestamp } => {
            w.u64(*client_timestamp);
            w.u64(*server_timestamp);
        }
    }
    debug_assert!(w.len() >= 4);
    w.finish()
}

/// Encodes a FRAMEOFDATA datagram as the given version (4.1+: with byte counts, assets and the
/// precision timestamp, which must then be `Some`).
pub fn encode_frame(frame: &FrameOfData, version: Version) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::new(MessageId::FrameOfData.as_u16());
    encode_frame_into(&mut w, frame, version)?;
    w.finish()
}

/// Encodes a MODELDEF datagram as the given version.
pub fn encode_model_definitions(defs: &ModelDefinitions, version: Version) -> Result<Vec<u8>, EncodeError> {
    let mut w = Writer::new(MessageId::ModelDef.as_u16());
    encode_model_definitions_into(&mut w, defs, version)?;
    w.finish()
}

/// Encodes CONNECT: the 264-byte 3.x form, or the 4.x form with options.
pub fn encode_connect(connect: &Connect) -> Result<Vec<u8>, EncodeError> {
    encode(&Message::Connect(connect.clone()), Version::V3_0)
}

/// Encodes SERVERINFO (279-byte payload).
pub fn encode_server_info(info: &ServerInfo) -> Result<Vec<u8>, EncodeError> {
    encode(&Message::ServerInfo(info.clone()), Version::V3_0)
}

/// Encodes a REQUEST carrying a command string (e.g. `"FrameRate"`).
pub fn encode_request(command: &str) -> Result<Vec<u8>, EncodeError> {
    encode(&Message::Request(command.to_owned()), Version::V3_0)
}

/// The 4-byte REQUEST_MODELDEF datagram.
pub fn encode_request_model_definitions() -> Vec<u8> {
    empty_packet(MessageId::RequestModelDef)
}

/// The 4-byte KEEPALIVE datagram.
pub fn encode_keepalive() -> Vec<u8> {
    empty_packet(MessageId::KeepAlive)
}

/// A header-only datagram of the given id.
pub fn empty_packet(id: MessageId) -> Vec<u8> {
    let [a, b] = id.as_u16().to_le_bytes();
    vec![a, b, 0, 0]
}
