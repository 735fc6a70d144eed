//! Integration tests of hrc-natnet, one binary:
//!
//! - `golden`: recorded Motive 2.1 / NatNet 3.0 packets and capture vs the SDK SampleClient printout;
//! - `roundtrip`: encode → decode per version, prefixes, random bytes, error kinds;
//! - `loopback`: `NatNetClient` ↔ `TestServer` (unicast 3.0/4.1, multicast, bad packets);
//! - `interop`: the PyPI `natnet` client against `TestServer`.

mod common;
mod golden;
mod interop;
mod loopback;
mod roundtrip;
