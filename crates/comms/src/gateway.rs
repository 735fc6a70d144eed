//! The communication layer's side of the bus: operator requests out, the decision
//! layer's reply to each request back (matched by request id), and robot-initiated
//! speech to whoever listens.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use hrc_bus::auth::Signer;
use hrc_bus::{BusError, Lcm, now_utime};
use hrc_msgs::{channels, hrc};
use tokio::sync::oneshot;

enum Waiter {
    Async(oneshot::Sender<hrc::RobotUtterance>),
    Blocking(mpsc::Sender<hrc::RobotUtterance>),
}

/// Waiting requests, and the ids of requests whose wait ended without a reply (their
/// reply, when it comes, is passed on as robot speech so that it is not lost).
#[derive(Default)]
struct Pending {
    waiting: HashMap<i64, Waiter>,
    expired: std::collections::VecDeque<i64>,
}

/// How many expired request ids are remembered.
const EXPIRED_KEPT: usize = 256;

type Waiters = Arc<Mutex<Pending>>;
type Listeners = Arc<Mutex<Vec<mpsc::Sender<hrc::RobotUtterance>>>>;

/// Sends operator requests and routes the replies. One router thread per gateway.
pub struct BusGateway {
    lcm: Lcm,
    signer: Arc<Signer>,
    waiting: Waiters,
    listeners: Listeners,
    next_id: AtomicI64,
    stop: Arc<AtomicBool>,
    router: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for BusGateway {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BusGateway").field("next_id", &self.next_id).finish_non_exhaustive()
    }
}

/// The gateway could not start.
#[derive(Debug)]
pub enum GatewayError {
    /// Subscribing failed.
    Bus(BusError),
    /// The router thread could not be spawned.
    Thread(std::io::Error),
}

impl std::fmt::Display for GatewayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GatewayError::Bus(e) => write!(f, "bus: {e}"),
            GatewayError::Thread(e) => write!(f, "cannot start the speech router: {e}"),
        }
    }
}

impl std::error::Error for GatewayError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            GatewayError::Bus(e) => Some(e),
            GatewayError::Thread(e) => Some(e),
        }
    }
}

impl From<BusError> for GatewayError {
    fn from(e: BusError) -> Self {
        GatewayError::Bus(e)
    }
}

/// A request as the communication layer knows it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Ask {
    /// `"alexa"`, `"shell"`, `"scripted"`.
    pub channel: String,
    /// The voice session, if any.
    pub session_id: String,
    /// Intent name.
    pub intent: String,
    /// Slots: (name, value heard, resolved id).
    pub slots: Vec<(String, String, String)>,
    /// Raw text, when known.
    pub text: String,
}

impl Ask {
    /// Typed words on `channel`, understood as the voice model understands them
    /// ([`crate::intents::parse_text`]).
    pub fn from_text(channel: &str, text: &str) -> Ask {
        let (intent, slots) = crate::intents::parse_text(text);
        Ask {
            channel: channel.to_owned(),
            session_id: String::new(),
            intent,
            slots: slots.into_iter().map(|s| (s.name, s.value, s.resolved_id)).collect(),
            text: text.to_owned(),
        }
    }

    /// The same, a yes or a no tied to the proposal it answers (`proposal_id`, when the
    /// channel knows it); any other intent as it is.
    pub fn answering(mut self, proposal_id: Option<i64>) -> Ask {
        use crate::intents::names;
        if let Some(id) = proposal_id
            && (self.intent == names::YES || self.intent == names::NO)
        {
            self.slots.push((names::SLOT_PROPOSAL.into(), id.to_string(), String::new()));
        }
        self
    }
}

impl BusGateway {
    /// A gateway on `lcm` whose requests `signer` stamps. Request ids start from the
    /// clock so that two gateways (a shell and the voice endpoint) do not collide.
    pub fn new(lcm: &Lcm, signer: Arc<Signer>) -> Result<BusGateway, GatewayError> {
        let utterances = lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 256)?;
        let waiting: Waiters = Arc::default();
        let listeners: Listeners = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let router = {
            let (waiting, listeners, stop) = (waiting.clone(), listeners.clone(), stop.clone());
            std::thread::Builder::new()
                .name("speech-router".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let Ok(Some(Ok(u))) = utterances.recv_timeout(Duration::from_millis(50)) else { continue };
                        let mut u = u.msg;
                        if u.reply_to != 0 {
                            let mut p = waiting.lock().unwrap_or_else(PoisonError::into_inner);
                            match p.waiting.remove(&u.reply_to) {
                                Some(Waiter::Async(tx)) => drop(tx.send(u.clone())),
                                Some(Waiter::Blocking(tx)) => drop(tx.send(u.clone())),
                                None => {
                                    // A reply to our request that came too late: nobody
                                    // heard it, so it is spoken as robot speech.
                                    if let Some(i) = p.expired.iter().position(|id| *id == u.reply_to) {
                                        p.expired.remove(i);
                                        u.reply_to = 0;
                                        if u.kind == hrc::RobotUtterance::KIND_REPLY {
                                            u.kind = hrc::RobotUtterance::KIND_ANNOUNCEMENT;
                                        }
                                    }
                                }
                            }
                        }
                        let mut l = listeners.lock().unwrap_or_else(PoisonError::into_inner);
                        l.retain(|tx| tx.send(u.clone()).is_ok());
                    }
                })
                .map_err(GatewayError::Thread)?
        };
        Ok(BusGateway {
            lcm: lcm.clone(),
            signer,
            waiting,
            listeners,
            next_id: AtomicI64::new(now_utime().saturating_mul(1000)),
            stop,
            router: Some(router),
        })
    }

    /// Every utterance from now on (replies to anyone, proposals, announcements).
    pub fn listen(&self) -> mpsc::Receiver<hrc::RobotUtterance> {
        let (tx, rx) = mpsc::channel();
        self.listeners.lock().unwrap_or_else(PoisonError::into_inner).push(tx);
        rx
    }

    fn message(&self, ask: &Ask) -> hrc::OperatorRequest {
        let slots: Vec<hrc::Slot> = ask
            .slots
            .iter()
            .take(i8::MAX as usize)
            .map(|(n, v, r)| hrc::Slot { name: n.clone(), value: v.clone(), resolved_id: r.clone() })
            .collect();
        hrc::OperatorRequest {
            utime: now_utime(),
            request_id: self.next_id.fetch_add(1, Ordering::Relaxed) + 1,
            channel: ask.channel.clone(),
            session_id: ask.session_id.clone(),
            intent: ask.intent.clone(),
            num_slots: slots.len() as i8,
            slots,
            text: ask.text.clone(),
            auth: hrc::Auth::default(),
        }
    }

    /// Registers the waiter under a new request id and publishes the request. The guard
    /// forgets the waiter however the wait ends (also when the caller's future is dropped).
    fn send(&self, ask: &Ask, waiter: Waiter) -> Result<WaitGuard<'_>, BusError> {
        let msg = self.message(ask);
        self.waiting.lock().unwrap_or_else(PoisonError::into_inner).waiting.insert(msg.request_id, waiter);
        let guard = WaitGuard { gateway: self, id: msg.request_id };
        self.lcm.publish_signed(channels::OPERATOR_REQUEST, &msg, &self.signer)?;
        Ok(guard)
    }

    /// Publishes the request and waits up to `timeout` for its reply.
    pub async fn ask(&self, ask: &Ask, timeout: Duration) -> Result<Option<hrc::RobotUtterance>, BusError> {
        let (tx, rx) = oneshot::channel();
        let _guard = self.send(ask, Waiter::Async(tx))?;
        Ok(tokio::time::timeout(timeout, rx).await.ok().and_then(Result::ok))
    }

    /// [`BusGateway::ask`] for threads without a runtime (the text channel).
    pub fn ask_blocking(&self, ask: &Ask, timeout: Duration) -> Result<Option<hrc::RobotUtterance>, BusError> {
        let (tx, rx) = mpsc::channel();
        let _guard = self.send(ask, Waiter::Blocking(tx))?;
        Ok(rx.recv_timeout(timeout).ok())
    }

    /// Requests waiting for a reply now.
    pub fn waiting(&self) -> usize {
        self.waiting.lock().unwrap_or_else(PoisonError::into_inner).waiting.len()
    }

    fn forget(&self, id: i64) {
        let mut p = self.waiting.lock().unwrap_or_else(PoisonError::into_inner);
        if p.waiting.remove(&id).is_some() {
            // Still waiting: the reply did not come in time.
            if p.expired.len() == EXPIRED_KEPT {
                p.expired.pop_front();
            }
            p.expired.push_back(id);
        }
    }
}

/// Forgets a waiter when its wait ends.
struct WaitGuard<'a> {
    gateway: &'a BusGateway,
    id: i64,
}

impl Drop for WaitGuard<'_> {
    fn drop(&mut self) {
        self.gateway.forget(self.id);
    }
}

impl Drop for BusGateway {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.router.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod error_tests {
    use super::GatewayError;
    use std::error::Error;

    #[test]
    fn a_gateway_error_keeps_its_cause_as_its_source() {
        let e = GatewayError::Thread(std::io::Error::other("no threads left"));
        assert!(e.source().is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()));
        assert_eq!(e.to_string(), "cannot start the speech router: no threads left");
    }
}
