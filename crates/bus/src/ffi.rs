//! The part of liblcm's C API (`lcm/lcm.h`, LCM 1.5.3) this crate uses.

use std::ffi::{c_char, c_int, c_uint, c_void};

#[repr(C)]
pub struct LcmT {
    _private: [u8; 0],
}

#[repr(C)]
pub struct LcmSubscriptionT {
    _private: [u8; 0],
}

#[repr(C)]
pub struct LcmRecvBuf {
    pub data: *mut c_void,
    pub data_size: u32,
    pub recv_utime: i64,
    pub lcm: *mut LcmT,
}

pub type LcmMsgHandler = unsafe extern "C" fn(rbuf: *const LcmRecvBuf, channel: *const c_char, user: *mut c_void);

#[link(name = "lcm")]
unsafe extern "C" {
    pub fn lcm_create(provider: *const c_char) -> *mut LcmT;
    pub fn lcm_destroy(lcm: *mut LcmT);
    pub fn lcm_get_fileno(lcm: *mut LcmT) -> c_int;
    pub fn lcm_subscribe(
        lcm: *mut LcmT,
        channel: *const c_char,
        handler: LcmMsgHandler,
        userdata: *mut c_void,
    ) -> *mut LcmSubscriptionT;
    pub fn lcm_unsubscribe(lcm: *mut LcmT, handler: *mut LcmSubscriptionT) -> c_int;
    pub fn lcm_publish(lcm: *mut LcmT, channel: *const c_char, data: *const c_void, datalen: c_uint) -> c_int;
    pub fn lcm_handle_timeout(lcm: *mut LcmT, timeout_millis: c_int) -> c_int;
    pub fn lcm_subscription_set_queue_capacity(handler: *mut LcmSubscriptionT, num_messages: c_int) -> c_int;
}
