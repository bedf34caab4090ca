//! Who the dashboard answers: its address and token rules, the `Host` names it answers to on
//! loopback (against DNS rebinding), the token every route but the page needs, and the
//! same-origin JSON requests teaching needs.

use super::{refuse, App, DashboardError};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::Response;
use std::net::SocketAddr;

/// Parses `--dashboard`: `HOST:PORT`, or a port alone (on loopback, 127.0.0.1).
pub fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    if let Ok(a) = text.parse::<SocketAddr>() {
        return Ok(a);
    }
    text.parse::<u16>()
        .map(|port| SocketAddr::from(([127, 0, 0, 1], port)))
        .map_err(|_| format!("expected HOST:PORT or a port (e.g. 127.0.0.1:8080), got {text:?}"))
}

/// Checks a token given by the user (its value is never echoed).
pub fn check_token(token: &str) -> Result<(), DashboardError> {
    let ok = (16..=256).contains(&token.len())
        && token
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_.~".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(DashboardError::Token(format!(
            "{} characters{}",
            token.chars().count(),
            if token.is_ascii() {
                ""
            } else {
                ", some not ASCII"
            }
        )))
    }
}

/// A new token: 128 random bits in hex.
pub(super) fn generate_token() -> Result<String, DashboardError> {
    use std::io::Read;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(DashboardError::Random)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Equal strings, in a time that does not depend on where they differ.
pub(super) fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

impl App {
    /// Whether the request names this server as it listens (on loopback, by its address or
    /// `localhost`; elsewhere any name).
    pub(super) fn host_ok(&self, headers: &HeaderMap) -> bool {
        let host = headers.get(header::HOST).and_then(|v| v.to_str().ok());
        match (&self.loopback_hosts, host) {
            (None, _) => true,
            (Some(names), Some(h)) => names.iter().any(|n| n.eq_ignore_ascii_case(h)),
            (Some(_), None) => false,
        }
    }

    /// Whether the request carries the token (header, or `query` where a page cannot set one),
    /// under a host name this server answers to.
    pub(super) fn authorised(&self, headers: &HeaderMap, query: Option<&str>) -> bool {
        if !self.host_ok(headers) {
            return false;
        }
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        bearer.or(query).is_some_and(|t| same(t, &self.token))
    }

    /// The checks every teaching request passes: token, same origin, a JSON body.
    pub(super) fn check_teaching(&self, headers: &HeaderMap) -> Result<(), Response> {
        if !self.authorised(headers, None) {
            return Err(refuse(
                StatusCode::UNAUTHORIZED,
                "unauthorised",
                "teaching needs the dashboard's token (Authorization: Bearer TOKEN)",
            ));
        }
        let text = |name| {
            headers
                .get(name)
                .and_then(|v: &HeaderValue| v.to_str().ok())
        };
        let same_origin = match (text(header::ORIGIN), text(header::HOST)) {
            (Some(origin), Some(host)) => origin == format!("http://{host}"),
            _ => false,
        };
        let fetch_site_ok = text(header::HeaderName::from_static("sec-fetch-site"))
            .is_none_or(|s| s == "same-origin");
        if !same_origin || !fetch_site_ok {
            return Err(refuse(
                StatusCode::FORBIDDEN,
                "cross_origin",
                format!(
                    "teaching is taken from the dashboard's own page only (Origin {:?}, Host {:?})",
                    text(header::ORIGIN).unwrap_or("none"),
                    text(header::HOST).unwrap_or("none")
                ),
            ));
        }
        let json = text(header::CONTENT_TYPE).is_some_and(|c| {
            c.split(';')
                .next()
                .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
        });
        if !json {
            return Err(refuse(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "malformed",
                "the body must be JSON (Content-Type: application/json)",
            ));
        }
        Ok(())
    }
}

/// The refusal of a request without the token.
pub(super) fn unauthorised() -> Response {
    refuse(
        StatusCode::UNAUTHORIZED,
        "unauthorised",
        "this needs the dashboard's token: open the address stork printed at start",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_and_tokens_are_checked() {
        assert_eq!(
            parse_addr("8080"),
            Ok(SocketAddr::from(([127, 0, 0, 1], 8080)))
        );
        assert_eq!(
            parse_addr("0.0.0.0:9000"),
            Ok(SocketAddr::from(([0, 0, 0, 0], 9000)))
        );
        assert!(parse_addr("localhost:80")
            .unwrap_err()
            .contains("HOST:PORT"));
        assert!(check_token("abcdefghijklmnop").is_ok());
        assert!(check_token("a-b_c.d~e0123456789").is_ok());
        for bad in [
            "short",
            "sixteen chars ok",
            "ünïcödé-tökens-here",
            &"x".repeat(257),
        ] {
            let e = check_token(bad).unwrap_err().to_string();
            assert!(e.contains("16 to 256 characters"), "{e}");
            assert!(!e.contains(bad), "the token is echoed: {e}");
        }
        let t = generate_token().unwrap();
        assert!(check_token(&t).is_ok() && t.len() == 32);
        assert_ne!(t, generate_token().unwrap());
    }

    #[test]
    fn tokens_compare_whole() {
        assert!(same("abc", "abc"));
        assert!(!same("abc", "abd") && !same("abc", "ab") && !same("", "a"));
    }
}
