//! The project's LCM messages: plain Rust structs generated at build time from
//! `lcm-types/*.lcm` by `hrc-lcmgen`, byte-compatible with every official LCM binding.
//!
//! - [`hrc`]: the message types (one module per LCM package);
//! - [`channels`]: the channel each type travels on;
//! - [`codec`]: the wire format and the [`Message`] trait (`encode`, `decode`);
//! - [`json`]: every type as JSON, with its JSON Schema ([`ToJson`]);
//! - [`AnyMessage`]: decoding by channel name, for tools that see every channel.
//!
//! ```
//! use hrc_msgs::{Message, hrc::Ur10eState};
//! let s = Ur10eState { seq: 7, ..Default::default() };
//! let bytes = s.encode().expect("no variable-length arrays to disagree");
//! assert_eq!(Ur10eState::decode(&bytes), Ok(s));
//! ```

pub mod codec;
pub mod json;

pub use codec::{DecodeError, EncodeError, Message};
pub use json::ToJson;

#[allow(clippy::all, clippy::pedantic, unused_parens, unused_braces)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/hrc_types.rs"));
}

/// The types of `lcm-types/conformance/`: the reference schema of the LCM notes and a
/// schema with every supported shape. Used by the interop tests; not sent on the bus.
#[allow(clippy::all, clippy::pedantic, unused_parens, unused_braces)]
pub mod conformance {
    include!(concat!(env!("OUT_DIR"), "/conformance_types.rs"));
}

pub use generated::hrc;

/// Channel names, one per message type (the README's channel table).
pub mod channels {
    /// [`crate::hrc::Ur10eState`], 500 Hz.
    pub const UR10E_STATE: &str = "HRC_UR10E_STATE";
    /// [`crate::hrc::JointVelocityCommand`], 500 Hz.
    pub const JOINT_VELOCITY_COMMAND: &str = "HRC_JOINT_VELOCITY_COMMAND";
    /// [`crate::hrc::MocapFrame`], 120 Hz.
    pub const MOCAP: &str = "HRC_MOCAP";
    /// [`crate::hrc::ActiveTask`], on change.
    pub const ACTIVE_TASK: &str = "HRC_ACTIVE_TASK";
    /// [`crate::hrc::ControlStatus`], 500 Hz.
    pub const CONTROL_STATUS: &str = "HRC_CONTROL_STATUS";
    /// [`crate::hrc::PredictionRequest`], on request.
    pub const PREDICTION_REQUEST: &str = "HRC_PREDICTION_REQUEST";
    /// [`crate::hrc::PredictionResult`], on request.
    pub const PREDICTION_RESULT: &str = "HRC_PREDICTION_RESULT";
    /// [`crate::hrc::OperatorRequest`], event-driven.
    pub const OPERATOR_REQUEST: &str = "HRC_OPERATOR_REQUEST";
    /// [`crate::hrc::RobotUtterance`], event-driven.
    pub const ROBOT_UTTERANCE: &str = "HRC_ROBOT_UTTERANCE";
    /// [`crate::hrc::DecisionState`], on change and at 2 Hz.
    pub const DECISION_STATE: &str = "HRC_DECISION_STATE";
    /// [`crate::hrc::BridgeStatus`], 2 Hz per bridge.
    pub const BRIDGE_STATUS: &str = "HRC_BRIDGE_STATUS";
    /// [`crate::hrc::NodeStatus`], 2 Hz per node.
    pub const NODE_STATUS: &str = "HRC_NODE_STATUS";

    /// Every channel with the LCM type it carries.
    pub const ALL: &[(&str, &str)] = &[
        (UR10E_STATE, "hrc.ur10e_state_t"),
        (JOINT_VELOCITY_COMMAND, "hrc.joint_velocity_command_t"),
        (MOCAP, "hrc.mocap_frame_t"),
        (ACTIVE_TASK, "hrc.active_task_t"),
        (CONTROL_STATUS, "hrc.control_status_t"),
        (PREDICTION_REQUEST, "hrc.prediction_request_t"),
        (PREDICTION_RESULT, "hrc.prediction_result_t"),
        (OPERATOR_REQUEST, "hrc.operator_request_t"),
        (ROBOT_UTTERANCE, "hrc.robot_utterance_t"),
        (DECISION_STATE, "hrc.decision_state_t"),
        (BRIDGE_STATUS, "hrc.bridge_status_t"),
        (NODE_STATUS, "hrc.node_status_t"),
    ];
}

macro_rules! any_message {
    ($($variant:ident($ty:ident) = $chan:ident),* $(,)?) => {
        /// A decoded message of any project channel.
        #[derive(Debug, Clone, PartialEq)]
        #[allow(missing_docs)]
        pub enum AnyMessage {
            $($variant(hrc::$ty),)*
        }

        /// Why a message seen on the bus could not be turned into an [`AnyMessage`].
        #[derive(Debug, Clone, PartialEq, Eq)]
        #[non_exhaustive]
        pub enum ChannelError {
            /// No project type is assigned to this channel.
            UnknownChannel(String),
            /// The bytes are not a valid message of the channel's type.
            Decode {
                /// The channel.
                channel: String,
                /// What is wrong.
                error: DecodeError,
            },
        }

        impl std::fmt::Display for ChannelError {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                match self {
                    Self::UnknownChannel(c) => write!(f, "no project type on channel {c:?}"),
                    Self::Decode { channel, error } => write!(f, "undecodable message on {channel}: {error}"),
                }
            }
        }

        impl std::error::Error for ChannelError {}

        impl AnyMessage {
            /// Decodes `bytes` as the type assigned to `channel`.
            pub fn decode(channel: &str, bytes: &[u8]) -> Result<Self, ChannelError> {
                match channel {
                    $(channels::$chan => hrc::$ty::decode(bytes)
                        .map(AnyMessage::$variant)
                        .map_err(|error| ChannelError::Decode { channel: channel.to_owned(), error }),)*
                    _ => Err(ChannelError::UnknownChannel(channel.to_owned())),
                }
            }

            /// The channel this message travels on.
            pub fn channel(&self) -> &'static str {
                match self {
                    $(AnyMessage::$variant(_) => channels::$chan,)*
                }
            }

            /// The LCM type name and JSON Schema of this message's type.
            pub fn type_json_schema(&self) -> (&'static str, &'static str) {
                match self {
                    $(AnyMessage::$variant(_) => (<hrc::$ty as Message>::TYPE_NAME, <hrc::$ty as ToJson>::JSON_SCHEMA),)*
                }
            }

            /// Appends the message's JSON form ([`ToJson`]) to `out`.
            pub fn write_json(&self, out: &mut String) {
                match self {
                    $(AnyMessage::$variant(m) => m.write_json(out),)*
                }
            }

            /// Its `utime` field, microseconds since the Unix epoch.
            pub fn utime(&self) -> i64 {
                match self {
                    $(AnyMessage::$variant(m) => m.utime,)*
                }
            }
        }
    };
}

any_message! {
    Ur10eState(Ur10eState) = UR10E_STATE,
    JointVelocityCommand(JointVelocityCommand) = JOINT_VELOCITY_COMMAND,
    Mocap(MocapFrame) = MOCAP,
    ActiveTask(ActiveTask) = ACTIVE_TASK,
    ControlStatus(ControlStatus) = CONTROL_STATUS,
    PredictionRequest(PredictionRequest) = PREDICTION_REQUEST,
    PredictionResult(PredictionResult) = PREDICTION_RESULT,
    OperatorRequest(OperatorRequest) = OPERATOR_REQUEST,
    RobotUtterance(RobotUtterance) = ROBOT_UTTERANCE,
    DecisionState(DecisionState) = DECISION_STATE,
    BridgeStatus(BridgeStatus) = BRIDGE_STATUS,
    NodeStatus(NodeStatus) = NODE_STATUS,
}
