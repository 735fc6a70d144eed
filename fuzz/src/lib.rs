//! The property every decoder target checks: arbitrary bytes never panic, and whatever
//! decodes re-encodes to bytes that decode to the same value.

use hrc_msgs::Message;

/// Decodes `data` as `T`; on success, checks the round trip.
pub fn check<T: Message + PartialEq + std::fmt::Debug>(data: &[u8]) {
    let Ok(v) = T::decode(data) else { return };
    let bytes = v.encode().expect("a decoded value has consistent lengths");
    assert_eq!(bytes.len(), data.len(), "the encoding has the decoded message's length");
    let again = T::decode(&bytes).expect("a re-encoded value decodes");
    // NaN payloads compare unequal; compare encodings then.
    if again != v {
        assert_eq!(again.encode().ok(), Some(bytes));
    }
}
