//! The token rule (docs/interface.md): bound to a loopback address, every page may control;
//! bound to any other address, a page must present the token printed at start in its `hello`
//! to send commands, calibration points or the head stream. Without it the page is view-only.

use std::io::Read;
use std::net::SocketAddr;

/// Whether a server bound to `bind` requires the token.
pub fn token_required(bind: &SocketAddr) -> bool {
    !bind.ip().is_loopback()
}

/// A fresh token: 128 bits from the operating system's random source, as 32 hex digits.
pub fn generate_token() -> std::io::Result<String> {
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Compares a presented token with the server's in time independent of where they differ.
pub fn token_matches(expected: &str, given: &str) -> bool {
    let (a, b) = (expected.as_bytes(), given.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// What a connection may do, given the server's token (if any) and the one its `hello` gave.
pub fn may_control(server_token: Option<&str>, presented: Option<&str>) -> bool {
    match server_token {
        None => true,
        Some(expected) => presented.is_some_and(|p| token_matches(expected, p)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_binds_need_no_token_others_do() {
        for addr in ["127.0.0.1:8080", "127.3.2.1:1", "[::1]:8080"] {
            assert!(!token_required(&addr.parse().unwrap()), "{addr}");
        }
        for addr in ["0.0.0.0:8080", "192.0.2.10:8080", "[::]:8080", "[2001:db8::1]:1"] {
            assert!(token_required(&addr.parse().unwrap()), "{addr}");
        }
    }

    #[test]
    fn tokens_are_fresh_hex_and_compared_exactly() {
        let (a, b) = (generate_token().unwrap(), generate_token().unwrap());
        assert_eq!(a.len(), 32);
        assert!(a.chars().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(a, b);
        assert!(token_matches(&a, &a.clone()));
        assert!(!token_matches(&a, &b));
        assert!(!token_matches(&a, &a[..31]));
        assert!(!token_matches(&a, ""));
        assert!(may_control(None, None));
        assert!(may_control(Some(&a), Some(&a)));
        assert!(!may_control(Some(&a), None));
        assert!(!may_control(Some(&a), Some(&b)));
    }
}
