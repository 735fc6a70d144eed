//! Typed LCM messaging over the official liblcm (1.5.3), the only crate that talks to
//! the bus.
//!
//! - [`Lcm`]: one LCM instance for a provider URL (`udpm://…`, `memq://`,
//!   `file:///…?mode=r|w`); `None` takes liblcm's default, which honours
//!   `LCM_DEFAULT_URL`. Cheap to clone; all clones share the instance.
//! - [`Lcm::publish`] encodes a [`Message`] into a per-thread buffer and sends it.
//! - [`Lcm::subscribe`] gives a [`Subscription<T>`]: a bounded queue filled while
//!   messages are dispatched, decoded when taken, with [`Stats`] (received, undecodable,
//!   dropped because the queue was full).
//! - Dispatching: [`Lcm::handle_timeout`] (blocking, from any one thread at a time),
//!   [`Lcm::spawn_dispatcher`] (a background thread), or [`Subscription::recv_timeout`]
//!   which dispatches itself when nobody else does; under tokio, [`AsyncDispatcher`]
//!   waits on LCM's file descriptor and [`Subscription::recv`] is `async`.
//! - [`auth`]: the cell key ([`auth::CellKey`]) and the `auth_t` field of the channels
//!   that can move the arm: [`auth::Signer`] stamps it, [`auth::Guard`] drops at a
//!   receiver what it must not take (unsigned, bad MAC, replayed, a second sender).
//! - [`log`]: LCM event logs read by the project itself, every length checked before it
//!   is trusted ([`log::LogReader`], [`log::validate`]).
//! - `ffi`: the part of liblcm's C API (LCM 1.5.3) this crate uses.
//!
//! # Thread safety
//! liblcm synchronises publish, subscribe and unsubscribe internally; its handle call
//! must not run on two threads at once, which this crate enforces with a mutex (a
//! second caller waits). Handlers only copy bytes into queues; they never run user code.
//! A subscription's queue is freed only when the LCM instance is destroyed, after which
//! liblcm calls no handler, so dropping a [`Subscription`] while another thread
//! dispatches is safe. [`Lcm`] and [`Subscription`] are `Send + Sync`.
//!
//! # Bad input
//! Bytes that do not decode as the subscription's type (wrong fingerprint, truncated,
//! absurd lengths, invalid UTF-8) come out as [`RecvError::Decode`] and are counted as
//! undecodable; the subscription keeps working and no other message is lost.

pub mod auth;
mod ffi;
pub mod log;

use std::cell::RefCell;
use std::collections::VecDeque;
use std::ffi::{CStr, CString, c_char, c_void};
use std::marker::PhantomData;
use std::os::fd::RawFd;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

pub use hrc_msgs::{AnyMessage, ChannelError, DecodeError, Message};

/// Default queue length of a subscription (messages kept while nobody takes them).
pub const DEFAULT_QUEUE: usize = 256;

/// Errors of the bus.
#[derive(Debug)]
#[non_exhaustive]
pub enum BusError {
    /// liblcm refused the provider URL (for `udpm`, usually a missing multicast route).
    Create {
        /// The URL, or `None` for liblcm's default.
        url: Option<String>,
    },
    /// A channel name or URL contains a NUL byte.
    Nul(String),
    /// A message could not be encoded.
    Encode {
        /// The channel.
        channel: String,
        /// Why.
        error: hrc_msgs::EncodeError,
    },
    /// liblcm reported an error when publishing.
    Publish {
        /// The channel.
        channel: String,
    },
    /// liblcm refused a subscription.
    Subscribe {
        /// The channel pattern.
        channel: String,
    },
    /// liblcm's handle call failed (for a `file` provider in read mode: the log ended).
    Handle,
    /// The log of a `file://` provider is not well formed (checked before liblcm reads
    /// it; see [`log`]).
    Log(log::LogError),
}

impl std::fmt::Display for BusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BusError::Create { url } => write!(
                f,
                "cannot create LCM for {}; for udpm the host needs a multicast route \
                 (on a machine without a network: `ip route add 224.0.0.0/4 dev lo` as root)",
                url.as_deref().unwrap_or("liblcm's default URL (LCM_DEFAULT_URL or udpm://239.255.76.67:7667?ttl=0)")
            ),
            BusError::Nul(s) => write!(f, "{s:?} contains a NUL byte"),
            BusError::Encode { channel, error } => write!(f, "cannot encode a message for {channel}: {error}"),
            BusError::Publish { channel } => write!(f, "liblcm failed to publish on {channel}"),
            BusError::Subscribe { channel } => write!(f, "liblcm refused to subscribe to {channel}"),
            BusError::Handle => write!(f, "liblcm's handle call failed (end of log, or the provider failed)"),
            BusError::Log(e) => write!(f, "the log cannot be read: {e}"),
        }
    }
}

impl std::error::Error for BusError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BusError::Log(e) => Some(e),
            _ => None,
        }
    }
}

/// A message as it came off the bus, before decoding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// The channel it arrived on.
    pub channel: String,
    /// When liblcm received it, microseconds since the Unix epoch (for a log: when it was recorded).
    pub recv_utime: i64,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// A decoded message with its envelope.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<T> {
    /// The channel it arrived on.
    pub channel: String,
    /// When liblcm received it, microseconds since the Unix epoch.
    pub recv_utime: i64,
    /// The message.
    pub msg: T,
}

/// A message that arrived but is not a valid message of the subscription's type.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum RecvError {
    /// The bytes do not decode as the expected type.
    Decode {
        /// The channel.
        channel: String,
        /// What is wrong.
        error: DecodeError,
    },
    /// No project type is assigned to the channel (subscriptions of [`AnyMessage`]).
    UnknownChannel(String),
    /// The subscription's [`auth::Guard`] dropped it.
    Refused {
        /// The channel.
        channel: String,
        /// Why.
        refusal: auth::Refusal,
    },
}

impl std::fmt::Display for RecvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecvError::Decode { channel, error } => write!(f, "undecodable message on {channel}: {error}"),
            RecvError::UnknownChannel(c) => write!(f, "message on unknown channel {c:?}"),
            RecvError::Refused { channel, refusal } => write!(f, "message on {channel} dropped: {refusal}"),
        }
    }
}

impl std::error::Error for RecvError {}

/// Counters of one subscription.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Messages that arrived.
    pub received: u64,
    /// Messages taken that did not decode (or came on an unknown channel).
    pub undecodable: u64,
    /// Messages discarded because the queue was full (oldest first).
    pub dropped: u64,
}

struct Queue {
    items: Mutex<VecDeque<RawMessage>>,
    capacity: usize,
    ready: Condvar,
    notify: tokio::sync::Notify,
    received: AtomicU64,
    undecodable: AtomicU64,
    dropped: AtomicU64,
    closed: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding one of these locks cannot leave the data inconsistent
    // (push/pop of whole items), so poisoning is ignored.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

unsafe extern "C" fn on_message(rbuf: *const ffi::LcmRecvBuf, channel: *const c_char, user: *mut c_void) {
    // SAFETY: liblcm passes the user pointer given to lcm_subscribe, which points to a
    // Queue that lives until lcm_destroy (see `Inner::drop`), and a valid buffer and
    // NUL-terminated channel for the duration of the call.
    let (queue, rbuf, channel) = unsafe { (&*(user as *const Queue), &*rbuf, CStr::from_ptr(channel)) };
    if queue.closed.load(Ordering::Acquire) {
        return;
    }
    let data = if rbuf.data.is_null() || rbuf.data_size == 0 {
        Vec::new()
    } else {
        // SAFETY: liblcm guarantees data_size readable bytes at data.
        unsafe { std::slice::from_raw_parts(rbuf.data as *const u8, rbuf.data_size as usize) }.to_vec()
    };
    let msg = RawMessage { channel: channel.to_string_lossy().into_owned(), recv_utime: rbuf.recv_utime, data };
    queue.received.fetch_add(1, Ordering::Relaxed);
    {
        let mut items = lock(&queue.items);
        if items.len() >= queue.capacity {
            items.pop_front();
            queue.dropped.fetch_add(1, Ordering::Relaxed);
        }
        items.push_back(msg);
    }
    queue.ready.notify_all();
    queue.notify.notify_waiters();
    queue.notify.notify_one();
}

struct Inner {
    ptr: NonNull<ffi::LcmT>,
    url: Option<String>,
    /// Serialises liblcm's handle calls.
    handling: Mutex<()>,
    /// Every queue ever subscribed; freed after lcm_destroy.
    queues: Mutex<Vec<*const Queue>>,
}

// SAFETY: liblcm documents all of its functions as internally synchronised and thread
// safe; the one exception (handle must not run concurrently) is guarded by `handling`.
unsafe impl Send for Inner {}
// SAFETY: as above.
unsafe impl Sync for Inner {}

impl Drop for Inner {
    fn drop(&mut self) {
        // SAFETY: ptr came from lcm_create and is destroyed once; afterwards liblcm
        // calls no handler, so the queues can be freed.
        unsafe { ffi::lcm_destroy(self.ptr.as_ptr()) };
        for q in lock(&self.queues).drain(..) {
            // SAFETY: each pointer came from Arc::into_raw in subscribe and is released once.
            drop(unsafe { Arc::from_raw(q) });
        }
    }
}

/// One LCM instance. Clones share it; it is destroyed when the last clone and the last
/// subscription are dropped.
#[derive(Clone)]
pub struct Lcm {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Lcm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lcm").field("url", &self.inner.url).finish()
    }
}

thread_local! {
    static ENCODE_BUF: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

impl Lcm {
    /// Creates an instance for a provider URL; `None` is liblcm's default (which honours
    /// the `LCM_DEFAULT_URL` environment variable).
    ///
    /// A `file://` URL that reads (given, or in `LCM_DEFAULT_URL`) has its whole log
    /// checked first ([`log::validate`]): liblcm's reader trusts the log's length fields.
    pub fn new(url: Option<&str>) -> Result<Lcm, BusError> {
        let effective = url.map(str::to_owned).or_else(|| std::env::var("LCM_DEFAULT_URL").ok());
        if let Some(path) = effective.as_deref().and_then(log::file_url_log) {
            log::validate(&path).map_err(BusError::Log)?;
        }
        let c_url = url.map(|u| CString::new(u).map_err(|_| BusError::Nul(u.to_owned()))).transpose()?;
        // SAFETY: a NULL or valid NUL-terminated provider string.
        let ptr = unsafe { ffi::lcm_create(c_url.as_ref().map_or(std::ptr::null(), |c| c.as_ptr())) };
        let ptr = NonNull::new(ptr).ok_or_else(|| BusError::Create { url: url.map(str::to_owned) })?;
        Ok(Lcm {
            inner: Arc::new(Inner {
                ptr,
                url: url.map(str::to_owned),
                handling: Mutex::new(()),
                queues: Mutex::new(Vec::new()),
            }),
        })
    }

    /// The URL it was created with (`None`: liblcm's default).
    pub fn url(&self) -> Option<&str> {
        self.inner.url.as_deref()
    }

    /// Publishes already-encoded bytes.
    pub fn publish_raw(&self, channel: &str, data: &[u8]) -> Result<(), BusError> {
        let c = CString::new(channel).map_err(|_| BusError::Nul(channel.to_owned()))?;
        let len = u32::try_from(data.len()).map_err(|_| BusError::Publish { channel: channel.to_owned() })?;
        // SAFETY: valid instance, channel and buffer of len bytes.
        let rc = unsafe { ffi::lcm_publish(self.inner.ptr.as_ptr(), c.as_ptr(), data.as_ptr().cast(), len) };
        if rc == 0 { Ok(()) } else { Err(BusError::Publish { channel: channel.to_owned() }) }
    }

    /// Encodes and publishes a message. The encoding buffer is kept per thread, so a
    /// publishing loop stops allocating for encoding after its first message.
    pub fn publish<T: Message>(&self, channel: &str, msg: &T) -> Result<(), BusError> {
        ENCODE_BUF.with(|buf| {
            let mut buf = buf.borrow_mut();
            msg.encode_into(&mut buf).map_err(|error| BusError::Encode { channel: channel.to_owned(), error })?;
            self.publish_raw(channel, &buf)
        })
    }

    /// [`Lcm::publish`], with the sender's id, sequence number and MAC stamped into the
    /// message's `auth_t` by `signer` (on a channel of [`auth::AUTHENTICATED`]; other
    /// channels are published as they are).
    pub fn publish_signed<T: Message>(&self, channel: &str, msg: &T, signer: &auth::Signer) -> Result<(), BusError> {
        ENCODE_BUF.with(|buf| {
            let mut buf = buf.borrow_mut();
            msg.encode_into(&mut buf).map_err(|error| BusError::Encode { channel: channel.to_owned(), error })?;
            signer.stamp(channel, &mut buf);
            self.publish_raw(channel, &buf)
        })
    }

    /// Subscribes to a channel (a regular expression in liblcm's syntax; plain names
    /// match themselves) with a queue of `queue_len` messages.
    pub fn subscribe<T: Message>(&self, channel: &str, queue_len: usize) -> Result<Subscription<T>, BusError> {
        let c = CString::new(channel).map_err(|_| BusError::Nul(channel.to_owned()))?;
        let queue = Arc::new(Queue {
            items: Mutex::new(VecDeque::with_capacity(queue_len.min(4096))),
            capacity: queue_len.max(1),
            ready: Condvar::new(),
            notify: tokio::sync::Notify::new(),
            received: AtomicU64::new(0),
            undecodable: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        });
        let user = Arc::into_raw(queue.clone());
        lock(&self.inner.queues).push(user);
        // SAFETY: valid instance and channel; `user` stays valid until lcm_destroy.
        let sub = unsafe { ffi::lcm_subscribe(self.inner.ptr.as_ptr(), c.as_ptr(), on_message, user as *mut c_void) };
        let sub = NonNull::new(sub).ok_or_else(|| BusError::Subscribe { channel: channel.to_owned() })?;
        // Our handler copies each message out at once; liblcm's own queue only needs to
        // hold what arrives between two handle calls.
        // SAFETY: a live subscription of this instance.
        unsafe { ffi::lcm_subscription_set_queue_capacity(sub.as_ptr(), 1024) };
        Ok(Subscription { lcm: self.clone(), sub, queue, guard: None, _ty: PhantomData })
    }

    /// [`Lcm::subscribe`] with a [`auth::Guard`]: what it refuses comes out as
    /// [`RecvError::Refused`] and is counted in [`Subscription::guard_stats`].
    pub fn subscribe_guarded<T: Message>(
        &self,
        channel: &str,
        queue_len: usize,
        guard: auth::Guard,
    ) -> Result<Subscription<T>, BusError> {
        let mut s = self.subscribe::<T>(channel, queue_len)?;
        s.guard = Some(Mutex::new(guard));
        Ok(s)
    }

    /// Waits up to `timeout` for one incoming message and dispatches it to the
    /// subscriptions. Returns whether a message was dispatched. Callers on several
    /// threads take turns.
    pub fn handle_timeout(&self, timeout: Duration) -> Result<bool, BusError> {
        let _turn = lock(&self.inner.handling);
        self.handle_locked(timeout)
    }

    fn handle_locked(&self, timeout: Duration) -> Result<bool, BusError> {
        // Round up: liblcm waits in whole milliseconds, and rounding a sub-millisecond wait
        // down to 0 would make a caller waiting for a deadline spin.
        let ms = i32::try_from(timeout.as_micros().div_ceil(1000)).unwrap_or(i32::MAX);
        // SAFETY: valid instance; the caller holds `handling`.
        let rc = unsafe { ffi::lcm_handle_timeout(self.inner.ptr.as_ptr(), ms) };
        match rc {
            r if r > 0 => Ok(true),
            0 => Ok(false),
            // A signal (Ctrl-C handled elsewhere in the process) interrupted the wait.
            _ if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted => Ok(false),
            _ => Err(BusError::Handle),
        }
    }

    /// The file descriptor that becomes readable when a message is waiting (for
    /// `poll`/`select` or an async reactor).
    pub fn fileno(&self) -> RawFd {
        // SAFETY: valid instance.
        unsafe { ffi::lcm_get_fileno(self.inner.ptr.as_ptr()) }
    }

    /// Starts a thread that dispatches until the returned guard is dropped or stopped.
    pub fn spawn_dispatcher(&self) -> Dispatcher {
        let stop = Arc::new(AtomicBool::new(false));
        let lcm = self.clone();
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("lcm-dispatch".into())
            .spawn(move || {
                while !flag.load(Ordering::Relaxed) {
                    if lcm.handle_timeout(Duration::from_millis(50)).is_err() {
                        // A failing provider (a finished log) would fail again at once.
                        std::thread::sleep(Duration::from_millis(50));
                    }
                }
            })
            .ok();
        Dispatcher { stop, thread }
    }
}

/// A background dispatching thread; stops when dropped.
#[derive(Debug)]
pub struct Dispatcher {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Dispatcher {
    /// Stops the thread and waits for it (at most one handle timeout, 50 ms).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Dispatcher {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// A decoding hook, implemented for every [`Message`] and for [`AnyMessage`].
pub trait Decodable: Sized {
    /// Decodes a message that arrived on `channel`.
    fn decode_from(channel: &str, data: &[u8]) -> Result<Self, RecvError>;
}

impl<T: Message> Decodable for T {
    fn decode_from(channel: &str, data: &[u8]) -> Result<Self, RecvError> {
        T::decode(data).map_err(|error| RecvError::Decode { channel: channel.to_owned(), error })
    }
}

/// Subscribing with this type decodes each message by its channel's project type.
#[derive(Debug, Clone, PartialEq)]
pub struct AnyOnChannel(pub AnyMessage);

impl Decodable for AnyOnChannel {
    fn decode_from(channel: &str, data: &[u8]) -> Result<Self, RecvError> {
        AnyMessage::decode(channel, data).map(AnyOnChannel).map_err(|e| match e {
            ChannelError::UnknownChannel(c) => RecvError::UnknownChannel(c),
            ChannelError::Decode { channel, error } => RecvError::Decode { channel, error },
            other => RecvError::UnknownChannel(other.to_string()),
        })
    }
}

impl Lcm {
    /// Subscribes with any [`Decodable`] type, e.g. [`AnyOnChannel`] on `".*"`.
    pub fn subscribe_as<T: Decodable>(&self, channel: &str, queue_len: usize) -> Result<Subscription<T>, BusError> {
        // The message bound of `subscribe` is only a convenience; the queue is untyped.
        let s = self.subscribe::<NeverDecoded>(channel, queue_len)?;
        Ok(s.retype())
    }
}

/// Placeholder type for untyped subscriptions; never decoded.
#[derive(Debug)]
struct NeverDecoded;

impl Message for NeverDecoded {
    const FINGERPRINT: u64 = 0;
    const TYPE_NAME: &'static str = "";
    const MIN_BODY_SIZE: usize = 0;
    fn encoded_body_size(&self) -> usize {
        0
    }
    fn encode_body(&self, _: &mut hrc_msgs::codec::Writer<'_>) -> Result<(), hrc_msgs::EncodeError> {
        Ok(())
    }
    fn decode_body(_: &mut hrc_msgs::codec::Reader<'_>) -> Result<Self, DecodeError> {
        Ok(NeverDecoded)
    }
}

/// A subscription whose messages decode as `T`. Unsubscribes when dropped.
pub struct Subscription<T> {
    lcm: Lcm,
    sub: NonNull<ffi::LcmSubscriptionT>,
    queue: Arc<Queue>,
    guard: Option<Mutex<auth::Guard>>,
    _ty: PhantomData<fn() -> T>,
}

// SAFETY: the subscription pointer is only passed to liblcm's synchronised unsubscribe;
// the queue is behind a mutex.
unsafe impl<T> Send for Subscription<T> {}
// SAFETY: as above.
unsafe impl<T> Sync for Subscription<T> {}

impl<T> std::fmt::Debug for Subscription<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscription").field("stats", &self.stats()).finish()
    }
}

impl<T> Subscription<T> {
    fn retype<U>(self) -> Subscription<U> {
        let this = std::mem::ManuallyDrop::new(self);
        // SAFETY: fields are moved out exactly once from a value that is not dropped.
        unsafe {
            Subscription {
                lcm: std::ptr::read(&this.lcm),
                sub: this.sub,
                queue: std::ptr::read(&this.queue),
                guard: std::ptr::read(&this.guard),
                _ty: PhantomData,
            }
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> Stats {
        Stats {
            received: self.queue.received.load(Ordering::Relaxed),
            undecodable: self.queue.undecodable.load(Ordering::Relaxed),
            dropped: self.queue.dropped.load(Ordering::Relaxed),
        }
    }

    /// The guard's counters (`None`: no guard).
    pub fn guard_stats(&self) -> Option<auth::GuardStats> {
        self.guard.as_ref().map(|g| lock(g).stats())
    }

    /// Messages waiting in the queue.
    pub fn pending(&self) -> usize {
        lock(&self.queue.items).len()
    }

    /// Takes the oldest raw message without decoding it.
    pub fn try_recv_raw(&self) -> Option<RawMessage> {
        lock(&self.queue.items).pop_front()
    }

    /// Waits up to `timeout` for a raw message, dispatching itself if no other thread is.
    pub fn recv_raw_timeout(&self, timeout: Duration) -> Result<Option<RawMessage>, BusError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(m) = self.try_recv_raw() {
                return Ok(Some(m));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let left = deadline - now;
            match self.lcm.inner.handling.try_lock() {
                Ok(_turn) => {
                    // Nobody else dispatches: do it here (bounded slices, so that a
                    // message dispatched to our queue by this call is seen promptly).
                    self.lcm.handle_locked(left.min(Duration::from_millis(100)))?;
                }
                Err(_) => {
                    // Another thread dispatches and will signal the queue.
                    let items = lock(&self.queue.items);
                    if items.is_empty() {
                        let _ = self.queue.ready.wait_timeout(items, left.min(Duration::from_millis(20)));
                    }
                }
            }
        }
    }
}

impl<T: Decodable> Subscription<T> {
    fn decode(&self, raw: RawMessage) -> Result<Received<T>, RecvError> {
        if let Some(g) = &self.guard
            && let Err(refusal) = lock(g).check(&raw.channel, &raw.data, now_utime())
        {
            return Err(RecvError::Refused { channel: raw.channel, refusal });
        }
        match T::decode_from(&raw.channel, &raw.data) {
            Ok(msg) => Ok(Received { channel: raw.channel, recv_utime: raw.recv_utime, msg }),
            Err(e) => {
                self.queue.undecodable.fetch_add(1, Ordering::Relaxed);
                Err(e)
            }
        }
    }

    /// Takes and decodes the oldest waiting message, if any.
    pub fn try_recv(&self) -> Option<Result<Received<T>, RecvError>> {
        self.try_recv_raw().map(|raw| self.decode(raw))
    }

    /// Waits up to `timeout` for a message (see [`Subscription::recv_raw_timeout`]).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Result<Received<T>, RecvError>>, BusError> {
        Ok(self.recv_raw_timeout(timeout)?.map(|raw| self.decode(raw)))
    }

    /// Waits for a message; needs an [`AsyncDispatcher`] (or another dispatcher) running.
    pub async fn recv(&self) -> Result<Received<T>, RecvError> {
        loop {
            let notified = self.queue.notify.notified();
            if let Some(raw) = self.try_recv_raw() {
                return self.decode(raw);
            }
            notified.await;
        }
    }
}

impl<T> Drop for Subscription<T> {
    fn drop(&mut self) {
        self.queue.closed.store(true, Ordering::Release);
        // SAFETY: a live subscription of this instance, unsubscribed once. The queue
        // stays allocated until lcm_destroy, so a dispatch in flight is harmless.
        unsafe { ffi::lcm_unsubscribe(self.lcm.inner.ptr.as_ptr(), self.sub.as_ptr()) };
    }
}

/// Dispatches an [`Lcm`] from a tokio runtime: waits until LCM's file descriptor is
/// readable, then handles everything waiting without blocking.
#[derive(Debug)]
pub struct AsyncDispatcher {
    task: tokio::task::JoinHandle<()>,
}

impl AsyncDispatcher {
    /// Spawns the dispatching task on the current runtime (which needs IO enabled).
    pub fn spawn(lcm: &Lcm) -> std::io::Result<AsyncDispatcher> {
        let source = FdRef { fd: lcm.fileno(), _keep_open: lcm.clone() };
        // SAFETY: the descriptor belongs to the LCM instance that `source` keeps alive,
        // so it stays open and unchanged for as long as the AsyncFd owns `source`.
        let fd = unsafe { tokio::io::unix::AsyncFd::register_with_interest(source, tokio::io::Interest::READABLE) }?;
        let lcm = lcm.clone();
        let task = tokio::spawn(async move {
            loop {
                let Ok(mut guard) = fd.readable().await else { return };
                // Drain what is there; handle_timeout(0) never blocks.
                loop {
                    match lcm.handle_timeout(Duration::ZERO) {
                        Ok(true) => continue,
                        Ok(false) => break,
                        Err(_) => return,
                    }
                }
                guard.clear_ready();
            }
        });
        Ok(AsyncDispatcher { task })
    }
}

impl Drop for AsyncDispatcher {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// LCM's descriptor, with a handle that keeps the instance (and so the descriptor) alive.
#[derive(Debug)]
struct FdRef {
    fd: RawFd,
    _keep_open: Lcm,
}

impl std::os::fd::AsRawFd for FdRef {
    fn as_raw_fd(&self) -> RawFd {
        self.fd
    }
}

/// Microseconds since the Unix epoch, the unit of every `utime` field.
pub fn now_utime() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}
