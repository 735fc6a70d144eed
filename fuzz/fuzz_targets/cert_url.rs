#![no_main]
// The certificate-chain URL rules: never a panic; an accepted URL is canonical (parsing
// its normalised form accepts it unchanged) and stays inside Amazon's bucket prefix.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(url) = hrc_alexa_verify::CertUrl::parse(text) {
        assert!(url.path().starts_with(hrc_alexa_verify::CERT_PATH_PREFIX), "{text:?} -> {url}");
        assert!(!url.path().split('/').any(|seg| seg == ".." || seg == "."), "{text:?} -> {url}");
        let again = hrc_alexa_verify::CertUrl::parse(url.as_str()).expect("the normalised URL is accepted");
        assert_eq!(again.as_str(), url.as_str());
    }
});
