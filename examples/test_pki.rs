//! Writes a throwaway PKI for TLS tests into a directory: a CA, a server
//! certificate for `localhost` and 127.0.0.1, two client certificates
//! (`CN=cell-a`, `CN=cell-b`) and a client certificate from another CA.
//! For tests and `.ci/run` only: the keys are written unencrypted.
//!
//!     cargo run --example test_pki -- DIR

#[path = "../tests/common/pki.rs"]
mod pki;

fn main() -> Result<(), String> {
    let dir = std::env::args().nth(1).ok_or("usage: test_pki DIR")?;
    pki::write(std::path::Path::new(&dir))?;
    println!(
        "{dir}: ca.pem, server.pem, server.key, cell-a.pem/.key, cell-b.pem/.key, rogue.pem/.key"
    );
    Ok(())
}
