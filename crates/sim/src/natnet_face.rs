//! The simulated mocap's NatNet face: the plant's mocap bodies served as Motive serves
//! rigid bodies in unicast mode, so that `hrc bridge natnet` (or any NatNet client) puts
//! them on the bus as it would a real capture system's.
//!
//! The command channel is on the bound port; the data stream goes out from the next
//! port, to every client that sent CONNECT. Rigid bodies are described in MODELDEF
//! (ids 1.. in the scene's order, the scene's names) and streamed in the world frame, so
//! the bridge needs no calibration. The server runs on its own thread: the plant hands
//! it the newest poses ([`NatNetFace::send`]), which it sends at once and between which
//! it answers requests.

use std::net::SocketAddrV4;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use hrc_natnet::server::{ServerConfig, ServerTransport, TestServer};
use hrc_natnet::{DataDescription, FrameOfData, ModelDefinitions, RigidBody, RigidBodyDescription, Version};

/// The NatNet server of the simulated mocap.
#[derive(Debug)]
pub struct NatNetFace {
    frames: mpsc::SyncSender<FrameOfData>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    command_addr: SocketAddrV4,
    bodies: usize,
    frame_number: i32,
}

/// The face could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NatNetFaceError {
    /// The command port is 0 or the last port: the data stream needs the next one.
    #[error("{bind}: give a port (the data stream goes out from the next one)")]
    NoDataPort {
        /// The command address asked for.
        bind: SocketAddrV4,
    },
    /// The NatNet server could not bind its sockets.
    #[error("NatNet server on {bind}: {source}")]
    Server {
        /// The command address asked for.
        bind: SocketAddrV4,
        /// The server's error.
        #[source]
        source: hrc_natnet::server::ServerError,
    },
    /// The server's thread could not be started.
    #[error("NatNet server thread: {0}")]
    Thread(#[source] std::io::Error),
}

impl NatNetFace {
    /// Serves NatNet 3.1 with command port `bind` and the data stream from the next port,
    /// describing `bodies` (the scene's mocap bodies, in order).
    pub fn bind(bind: SocketAddrV4, bodies: &[String]) -> Result<NatNetFace, NatNetFaceError> {
        let data_port =
            bind.port().checked_add(1).filter(|_| bind.port() != 0).ok_or(NatNetFaceError::NoDataPort { bind })?;
        let mut cfg = ServerConfig::new(bind, Version::new(3, 1));
        cfg.app_name = "hrc simulated mocap".to_owned();
        cfg.transport = ServerTransport::UnicastFromDataPort { data_port };
        cfg.models = ModelDefinitions {
            descriptions: bodies
                .iter()
                .enumerate()
                .map(|(i, name)| {
                    DataDescription::RigidBody(RigidBodyDescription {
                        name: name.clone(),
                        id: i as i32 + 1,
                        parent_id: -1,
                        ..RigidBodyDescription::default()
                    })
                })
                .collect(),
        };
        let mut server = TestServer::bind(cfg).map_err(|source| NatNetFaceError::Server { bind, source })?;
        let command_addr = match server.command_addr() {
            Ok(std::net::SocketAddr::V4(a)) => a,
            _ => bind,
        };
        let (frames, rx) = mpsc::sync_channel::<FrameOfData>(16);
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("natnet-face".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        // A client that vanished or a bad datagram is the client's
                        // problem; the server goes on.
                        let _ = server.poll(Duration::from_millis(2));
                        while let Ok(f) = rx.try_recv() {
                            let _ = server.send_frame(&f);
                        }
                    }
                })
                .map_err(NatNetFaceError::Thread)?
        };
        Ok(NatNetFace { frames, stop, thread: Some(thread), command_addr, bodies: bodies.len(), frame_number: 0 })
    }

    /// The command address clients connect to.
    pub fn command_addr(&self) -> SocketAddrV4 {
        self.command_addr
    }

    /// Sends one frame: each body's position (world frame, m) and orientation (w x y z),
    /// in the order given to [`NatNetFace::bind`], at controller time `time_s`.
    pub fn send(&mut self, time_s: f64, poses: &[([f64; 3], [f64; 4])]) {
        self.frame_number = self.frame_number.wrapping_add(1);
        let frame = FrameOfData {
            frame_number: self.frame_number,
            rigid_bodies: poses
                .iter()
                .take(self.bodies)
                .enumerate()
                .map(|(i, (p, q))| RigidBody {
                    id: i as i32 + 1,
                    position: p.map(|v| v as f32),
                    // NatNet orders the quaternion x y z w.
                    orientation: [q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32],
                    mean_error: 0.0,
                    params: RigidBody::TRACKING_VALID,
                })
                .collect(),
            timestamp: time_s,
            ..FrameOfData::default()
        };
        // A full queue means the server thread is behind: this frame is dropped, the
        // next one carries the newest poses.
        let _ = self.frames.try_send(frame);
    }
}

impl Drop for NatNetFace {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{NatNetFace, NatNetFaceError};
    use std::error::Error;
    use std::net::{Ipv4Addr, SocketAddrV4};

    #[test]
    fn a_port_taken_is_reported_with_the_servers_error_as_its_source() {
        let first = NatNetFace::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0), &[]);
        // Port 0 cannot be given: the data stream needs the next port.
        assert!(matches!(first, Err(NatNetFaceError::NoDataPort { .. })), "{first:?}");
        let taken = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let Ok(std::net::SocketAddr::V4(addr)) = taken.local_addr() else { panic!("an IPv4 address") };
        let e = NatNetFace::bind(addr, &["operator".to_owned()]).expect_err("the command port is taken");
        assert!(matches!(&e, NatNetFaceError::Server { bind, .. } if *bind == addr), "{e:?}");
        assert!(e.source().is_some(), "{e:?}");
        assert!(e.to_string().starts_with(&format!("NatNet server on {addr}: ")), "{e}");
    }
}
