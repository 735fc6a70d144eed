//! The NatNet bridge: Motive's stream → `HRC_MOCAP`, in the world frame and with the
//! scene's body names, plus its health on `HRC_BRIDGE_STATUS`.
//!
//! It connects (CONNECT, SERVERINFO, MODELDEF through `hrc_natnet::client`), converts
//! each frame's rigid bodies with the [`Calibration`], and publishes them with the
//! tracking-valid flag and mean marker error. A stream that falls silent for
//! [`SILENCE_S`] counts as lost: the bridge reports it and connects again. Undecodable
//! packets are counted by kind (logged once each) and never published.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use hrc_bus::now_utime;
use hrc_msgs::{channels, hrc};
use hrc_natnet::client::{ClientConfig, NatNetClient};
use hrc_natnet::{ErrorKind, FrameOfData};
use hrc_node::{Direction, NodeContext};

use crate::calibration::Calibration;
use crate::health::{Connection, Health};

/// The bridge's name on `HRC_BRIDGE_STATUS`.
pub const NAME: &str = "natnet";
/// No frame for this long: the stream is lost, s.
pub const SILENCE_S: f64 = 1.0;

/// Settings of the NatNet bridge.
#[derive(Debug, Clone)]
pub struct NatNetBridgeConfig {
    /// How to reach Motive.
    pub client: ClientConfig,
    /// Capture frame to world frame, names.
    pub calibration: Calibration,
    /// Wait between connection attempts.
    pub retry: Duration,
}

/// Counters of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NatNetBridgeStats {
    /// Frames published.
    pub frames: u64,
    /// Connections made.
    pub connects: u64,
    /// Packets that did not decode.
    pub decode_errors: u64,
}

/// How a bridge itself fails: the bus, or (the UR bridge) its program. The device's
/// errors are reported in its status and retried.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// Publishing or subscribing failed.
    #[error("bus: {0}")]
    Bus(#[source] hrc_bus::BusError),
    /// The UR bridge's program could not be made from its settings.
    #[error("program: {0}")]
    Program(#[source] hrc_rtde::script::ScriptError),
}

/// A NatNet frame as the bus's mocap frame; bodies named by `names` (the model
/// definitions' ids → names), then the calibration.
pub fn to_mocap(
    frame: &FrameOfData,
    names: &BTreeMap<i32, String>,
    calibration: &Calibration,
    clock_hz: u64,
    seq: i64,
    utime: i64,
) -> hrc::MocapFrame {
    let bodies: Vec<hrc::RigidBody> = frame
        .rigid_bodies
        .iter()
        .map(|rb| {
            let unnamed;
            let streamed = match names.get(&rb.id) {
                Some(n) => n.as_str(),
                None => {
                    unnamed = format!("rigid_body_{}", rb.id);
                    unnamed.as_str()
                }
            };
            let [qx, qy, qz, qw] = rb.orientation;
            let (position_m, quaternion_wxyz) = calibration
                .to_world(rb.position.map(f64::from), [f64::from(qw), f64::from(qx), f64::from(qy), f64::from(qz)]);
            // A pose that is not a number or not a rotation is not tracked, whatever the
            // flag says.
            let norm = rb.orientation.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
            let sane = rb.position.iter().all(|v| v.is_finite()) && (0.5..2.0).contains(&norm);
            hrc::RigidBody {
                id: rb.id,
                name: calibration.name(streamed).to_owned(),
                position_m,
                quaternion_wxyz,
                tracking_valid: rb.tracking_valid() && sane,
                mean_error_m: rb.mean_error,
            }
        })
        .collect();
    // Motive's own latency: camera mid-exposure to transmit, on its high-resolution clock.
    let latency_ms = if clock_hz > 0 && frame.transmit > frame.camera_mid_exposure && frame.camera_mid_exposure > 0 {
        ((frame.transmit - frame.camera_mid_exposure) as f64 / clock_hz as f64 * 1e3) as f32
    } else {
        0.0
    };
    hrc::MocapFrame {
        utime,
        seq,
        frame_number: i64::from(frame.frame_number),
        latency_ms,
        source: hrc::MocapFrame::SOURCE_NATNET,
        num_bodies: bodies.len() as i16,
        bodies,
        auth: hrc::Auth::default(),
    }
}

/// Runs the bridge until the context's shutdown: connects, publishes frames and its
/// status, reconnects.
pub fn run(ctx: &NodeContext, cfg: &NatNetBridgeConfig) -> Result<NatNetBridgeStats, BridgeError> {
    let lcm = &ctx.lcm;
    let node = &ctx.health;
    let out_mocap = node.stream(channels::MOCAP, Direction::Out);
    node.ready();
    let bus = BridgeError::Bus;
    let mut health = Health::new(NAME);
    let mut stats = NatNetBridgeStats::default();
    let mut seq = 0i64;
    let publish_status = |health: &mut Health, force: bool| health.publish_status(lcm, force).map_err(bus);
    while !ctx.shutdown.is_set() {
        health.set_connection(Connection::Connecting, "");
        publish_status(&mut health, true)?;
        let mut client = match NatNetClient::connect(cfg.client.clone()) {
            Ok(c) => c,
            Err(e) => {
                health.set_connection(Connection::Disconnected, &e.to_string());
                node.degraded(&format!("Motive is not connected: {e}"));
                publish_status(&mut health, true)?;
                let until = Instant::now() + cfg.retry;
                while !ctx.shutdown.is_set() && Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(20));
                    node.beat(now_utime());
                    publish_status(&mut health, false)?;
                }
                continue;
            }
        };
        stats.connects += 1;
        let info = client.server_info().clone();
        health.set_connection(Connection::Connected, "");
        health.set_forwarding(true, "");
        node.recovered();
        tracing::info!(
            "{NAME}: {} {} streaming NatNet {} ({})",
            info.app_name,
            info.app_version,
            client.version(),
            if client.is_multicast() { "multicast" } else { "unicast" }
        );
        let mut seen_errors = [0u64; ErrorKind::COUNT];
        let mut last_frame = Instant::now();
        let lost = loop {
            if ctx.shutdown.is_set() {
                break None;
            }
            let got = client.recv_frame(Duration::from_millis(50));
            let now = Instant::now();
            node.beat(now_utime());
            // Decode errors the client counted since the last look.
            let counted = client.stats().decode_errors_by_kind;
            for k in ErrorKind::ALL {
                let new = counted[k.index()].saturating_sub(seen_errors[k.index()]);
                for _ in 0..new {
                    health.decode_error(k.as_str(), "a packet from the server did not decode; it was dropped");
                }
                stats.decode_errors += new;
            }
            seen_errors = counted;
            match got {
                Ok(Some(frame)) => {
                    last_frame = now;
                    seq += 1;
                    let msg = to_mocap(
                        &frame,
                        client.rigid_body_names(),
                        &cfg.calibration,
                        info.high_res_clock_frequency,
                        seq,
                        now_utime(),
                    );
                    ctx.publish(channels::MOCAP, &msg).map_err(bus)?;
                    node.count(out_mocap);
                    health.sample(now);
                    stats.frames += 1;
                }
                Ok(None) => {}
                Err(e) => break Some(e.to_string()),
            }
            if now.duration_since(last_frame).as_secs_f64() > SILENCE_S {
                break Some(format!("no frame for {SILENCE_S} s"));
            }
            publish_status(&mut health, false)?;
        };
        drop(client);
        match lost {
            Some(why) => {
                node.degraded(&format!("the Motive stream was lost: {why}"));
                health.set_connection(Connection::Disconnected, &why)
            }
            None => health.set_connection(Connection::Disconnected, "stopped"),
        }
        publish_status(&mut health, true)?;
    }
    Ok(stats)
}
