//! Socket set-up that std cannot do alone: a multicast receiver bound with `SO_REUSEADDR`, so
//! several NatNet clients on one machine can share the data port (as the SDK clients do).

use std::io;
use std::net::{Ipv4Addr, UdpSocket};

/// Binds a UDP socket to the data `port` with `SO_REUSEADDR` and joins `group` on `interface`.
///
/// On Linux the socket is bound to the group address, so it receives only that group's
/// datagrams; elsewhere to the wildcard address. On non-Unix targets `SO_REUSEADDR` is not set
/// (std binds without it), so the port cannot be shared there.
pub(crate) fn bind_multicast_receiver(group: Ipv4Addr, port: u16, interface: Ipv4Addr) -> io::Result<UdpSocket> {
    let bind_ip = if cfg!(target_os = "linux") { group } else { Ipv4Addr::UNSPECIFIED };
    let socket = bind_reuse(bind_ip, port)?;
    socket.join_multicast_v4(&group, &interface)?;
    Ok(socket)
}

#[cfg(unix)]
fn bind_reuse(ip: Ipv4Addr, port: u16) -> io::Result<UdpSocket> {
    use std::os::fd::{FromRawFd, OwnedFd};

    #[cfg(target_os = "linux")]
    let kind = libc::SOCK_DGRAM | libc::SOCK_CLOEXEC;
    #[cfg(not(target_os = "linux"))]
    let kind = libc::SOCK_DGRAM;

    // SAFETY: plain FFI call with constant arguments; the result is checked below.
    let fd = unsafe { libc::socket(libc::AF_INET, kind, 0) };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: `fd` is a freshly created, valid descriptor that nothing else owns; `OwnedFd`
    // closes it on every early return below.
    let owned = unsafe { OwnedFd::from_raw_fd(fd) };

    let one: libc::c_int = 1;
    // SAFETY: `one` outlives the call and the length matches its type.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_REUSEADDR,
            (&one as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }

    // SAFETY: `sockaddr_in` is plain old data; all-zero is a valid value (fields set below).
    let mut addr: libc::sockaddr_in = unsafe { std::mem::zeroed() };
    addr.sin_family = libc::AF_INET as libc::sa_family_t;
    addr.sin_port = port.to_be();
    addr.sin_addr = libc::in_addr { s_addr: u32::from_ne_bytes(ip.octets()) };
    // SAFETY: `addr` is a valid `sockaddr_in` that outlives the call; the length is its size.
    let rc = unsafe {
        libc::bind(
            fd,
            (&addr as *const libc::sockaddr_in).cast(),
            std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(UdpSocket::from(owned))
}

#[cfg(not(unix))]
fn bind_reuse(ip: Ipv4Addr, port: u16) -> io::Result<UdpSocket> {
    UdpSocket::bind((ip, port))
}
