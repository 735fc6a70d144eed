#![no_main]
// An RTDE byte stream, split at a fuzzed point, as a client (controller packages) and as
// the server (client packages) reads it, in v1 and v2: never a panic; every package the
// framer hands out is within its size limit, and one that decodes re-encodes to a package
// that decodes and re-encodes to the same bytes (byte equality: NaN frequencies are fine).
use hrc_rtde::{ClientMessage, ControllerMessage, Framer, ProtocolVersion, Sender};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&cut, rest)) = data.split_first() else { return };
    let cut = usize::from(cut).min(rest.len());
    for sender in [Sender::Controller, Sender::Client] {
        for version in [ProtocolVersion::V1, ProtocolVersion::V2] {
            let mut f = Framer::new(sender);
            f.set_protocol_version(version);
            let max = f.max_package_len();
            f.push(&rest[..cut]);
            let mut fed_all = false;
            loop {
                match f.next_frame() {
                    Ok(Some(frame)) => {
                        assert!(frame.payload.len() + 3 <= max);
                        let (t, p) = (frame.package_type, frame.payload.to_vec());
                        if let Ok(m) = ClientMessage::decode(t, &p, version) {
                            let mut out = Vec::new();
                            if m.encode(version, &mut out).is_ok() {
                                let again = ClientMessage::decode(t, &out[3..], version).expect("re-encoded decodes");
                                let mut out2 = Vec::new();
                                again.encode(version, &mut out2).expect("encodes again");
                                assert_eq!(out, out2, "{m:?}");
                            }
                        }
                        if let Ok(m) = ControllerMessage::decode(t, &p, version) {
                            let mut out = Vec::new();
                            if m.encode(version, &mut out).is_ok() {
                                let again =
                                    ControllerMessage::decode(t, &out[3..], version).expect("re-encoded decodes");
                                let mut out2 = Vec::new();
                                again.encode(version, &mut out2).expect("encodes again");
                                assert_eq!(out, out2, "{m:?}");
                            }
                        }
                    }
                    Ok(None) if !fed_all => {
                        f.push(&rest[cut..]);
                        fed_all = true;
                    }
                    Ok(None) | Err(_) => break,
                }
            }
        }
    }
});
