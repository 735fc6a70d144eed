#![no_main]
// NatNet datagrams in every supported version: never a panic, and a frame that decodes
// and re-encodes decodes to the same frame.
use hrc_natnet::{Message, Version, decode, encode_frame};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    for v in [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1] {
        if let Ok(Message::FrameOfData(f)) = decode(data, v)
            && let Ok(bytes) = encode_frame(&f, v)
        {
            match decode(&bytes, v) {
                Ok(Message::FrameOfData(g)) => assert_eq!(*f, *g, "{v}"),
                other => panic!("re-encoded frame did not decode ({v}): {other:?}"),
            }
        }
    }
});
