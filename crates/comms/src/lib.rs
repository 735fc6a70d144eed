//! The communication layer (paper sec. III).
//!
//! - [`endpoint`]: the Alexa custom-skill web endpoint on hyper, with request
//!   verification on by default (`hrc-alexa-verify`);
//! - [`alexa`]: the request and response JSON;
//! - [`intents`]: the vocabulary shared by the skill, the text channel and the decision
//!   node (intent names, slots, the mapping to decision commands, the text parser);
//! - [`gateway`]: [`BusGateway`], operator requests on the bus and their replies;
//! - [`sinks`]: robot-initiated speech (console, espeak-ng);
//! - [`signer`]: [`signer::LocalSigner`], a local stand-in for Alexa's request signing
//!   (a throw-away root and an `echo-api.amazon.com` leaf), so that scripted runs and
//!   tests pass every verification rule;
//! - [`server`]: the HTTP/1.1 server under the endpoint and the operator panel
//!   (connection caps that close the longest idle connection, TLS, graceful shutdown);
//! - [`client`]: [`client::post`], a small HTTP/1.1 client for the endpoint's callers
//!   (the scripted operator, tests).

pub mod alexa;
pub mod client;
pub mod endpoint;
pub mod gateway;
pub mod intents;
pub mod server;
pub mod signer;
pub mod sinks;

pub use endpoint::{EndpointConfig, EndpointStats, TlsConfigError, serve, tls_config};
pub use gateway::{Ask, BusGateway, GatewayError};
