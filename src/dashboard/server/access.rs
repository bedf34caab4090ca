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

/// Why a request is refused: its status, a short reason and a message that states the rule
/// broken and the value that broke it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Refusal {
    /// The HTTP status.
    pub status: StatusCode,
    /// The `reason` field of the answer.
    pub reason: &'static str,
    /// The `message` field of the answer.
    pub message: String,
}

impl Refusal {
    fn new(status: StatusCode, reason: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            reason,
            message: message.into(),
        }
    }

    /// The answer sent.
    pub(super) fn response(&self) -> Response {
        refuse(self.status, self.reason, self.message.clone())
    }
}

/// A header's value as text, if it has one.
fn text(headers: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    headers
        .get(name)
        .and_then(|v: &HeaderValue| v.to_str().ok())
}

impl App {
    /// Whether the request names this server as it listens (on loopback, by its address or
    /// `localhost`; elsewhere any name); the refusal, 421 `wrong_host`, names the host given
    /// and those answered to.
    pub(super) fn check_host(&self, headers: &HeaderMap) -> Result<(), Refusal> {
        let host = text(headers, header::HOST);
        let ok = match (&self.loopback_hosts, host) {
            (None, _) => true,
            (Some(names), Some(h)) => names.iter().any(|n| n.eq_ignore_ascii_case(h)),
            (Some(_), None) => false,
        };
        if ok {
            return Ok(());
        }
        let names = self
            .loopback_hosts
            .as_deref()
            .unwrap_or_default()
            .join(" or ");
        Err(Refusal::new(
            StatusCode::MISDIRECTED_REQUEST,
            "wrong_host",
            format!(
                "this server listens on loopback and answers to Host {names} only, got {}: \
                 open it by its address or localhost",
                host.map_or_else(|| "none".to_string(), |h| format!("{h:?}"))
            ),
        ))
    }

    /// Whether the request carries the token (header, or `query` where a page cannot set one).
    fn has_token(&self, headers: &HeaderMap, query: Option<&str>) -> bool {
        let bearer = text(headers, header::AUTHORIZATION).and_then(|v| v.strip_prefix("Bearer "));
        bearer.or(query).is_some_and(|t| same(t, &self.token))
    }

    /// The checks every route but the page passes: a host name this server answers to, then
    /// the token.
    pub(super) fn authorised(
        &self,
        headers: &HeaderMap,
        query: Option<&str>,
    ) -> Result<(), Refusal> {
        self.check_host(headers)?;
        if self.has_token(headers, query) {
            Ok(())
        } else {
            Err(Refusal::new(
                StatusCode::UNAUTHORIZED,
                "unauthorised",
                "this needs the dashboard's token: open the address stork printed at start",
            ))
        }
    }

    /// The checks every teaching request passes: host, token, same origin, a JSON body.
    pub(super) fn check_teaching(&self, headers: &HeaderMap) -> Result<(), Refusal> {
        self.check_host(headers)?;
        if !self.has_token(headers, None) {
            return Err(Refusal::new(
                StatusCode::UNAUTHORIZED,
                "unauthorised",
                "teaching needs the dashboard's token (Authorization: Bearer TOKEN)",
            ));
        }
        let (origin, host) = (text(headers, header::ORIGIN), text(headers, header::HOST));
        let own = host.map(|h| format!("http://{h}"));
        if origin.is_none() || origin != own.as_deref() {
            return Err(Refusal::new(
                StatusCode::FORBIDDEN,
                "cross_origin",
                format!(
                    "teaching is taken from the dashboard's own page only: its Origin must be \
                     {}, got {}",
                    own.map_or_else(|| "http:// + Host".to_string(), |o| format!("{o:?}")),
                    origin.map_or_else(|| "none".to_string(), |o| format!("{o:?}"))
                ),
            ));
        }
        let fetch_site = text(headers, header::HeaderName::from_static("sec-fetch-site"));
        if let Some(site) = fetch_site.filter(|s| *s != "same-origin") {
            return Err(Refusal::new(
                StatusCode::FORBIDDEN,
                "cross_origin",
                format!(
                    "teaching is taken from the dashboard's own page only: the browser sent it \
                     from another site (Sec-Fetch-Site {site:?}, same-origin needed)"
                ),
            ));
        }
        let json = text(headers, header::CONTENT_TYPE).is_some_and(|c| {
            c.split(';')
                .next()
                .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
        });
        if !json {
            return Err(Refusal::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "malformed",
                format!(
                    "the body must be JSON (Content-Type: application/json), got Content-Type {}",
                    text(headers, header::CONTENT_TYPE)
                        .map_or_else(|| "none".to_string(), |c| format!("{c:?}"))
                ),
            ));
        }
        Ok(())
    }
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

    const TOKEN: &str = "0123456789abcdef";

    /// An app bound to 127.0.0.1:8080.
    fn app() -> App {
        let (_, live) = tokio::sync::watch::channel(crate::dashboard::Live::default());
        let (_, board) = tokio::sync::watch::channel(crate::dashboard::Board::default());
        let (commands, _) = tokio::sync::mpsc::channel(1);
        App {
            loopback_hosts: Some(std::sync::Arc::from(vec![
                "127.0.0.1:8080".to_string(),
                "localhost:8080".to_string(),
            ])),
            token: std::sync::Arc::from(TOKEN),
            watchers: crate::dashboard::Watchers { live, board },
            commands,
            pages: Default::default(),
        }
    }

    /// The headers of a teaching request from the page, with `changes` on top.
    fn teaching(changes: &[(&'static str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        let bearer = format!("Bearer {TOKEN}");
        for (k, v) in [
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:8080"),
            ("authorization", bearer.as_str()),
            ("content-type", "application/json"),
            ("sec-fetch-site", "same-origin"),
        ]
        .into_iter()
        .chain(changes.iter().copied())
        {
            h.insert(k, HeaderValue::from_str(v).unwrap());
        }
        h
    }

    #[test]
    fn a_request_from_the_page_passes() {
        assert_eq!(app().check_teaching(&teaching(&[])), Ok(()));
        assert_eq!(
            app().check_teaching(&teaching(&[
                ("host", "localhost:8080"),
                ("origin", "http://localhost:8080")
            ])),
            Ok(())
        );
    }

    #[test]
    fn a_wrong_host_is_refused_as_such_even_with_the_token() {
        let rebound = [
            ("host", "evil.example:8080"),
            ("origin", "http://evil.example:8080"),
        ];
        let r = app().check_teaching(&teaching(&rebound)).unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (421, "wrong_host"), "{r:?}");
        assert!(
            r.message.contains("\"evil.example:8080\"")
                && r.message.contains("127.0.0.1:8080 or localhost:8080"),
            "{}",
            r.message
        );
        // The state and the event stream, with the token in the query, answer the same.
        let r = app()
            .authorised(&teaching(&rebound), Some(TOKEN))
            .unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (421, "wrong_host"));
        let mut no_host = teaching(&[]);
        no_host.remove(header::HOST);
        let r = app().check_host(&no_host).unwrap_err();
        assert!(r.message.contains("got none"), "{}", r.message);
        // Bound elsewhere than loopback, any name is answered.
        let open = App {
            loopback_hosts: None,
            ..app()
        };
        assert_eq!(open.check_teaching(&teaching(&rebound)), Ok(()));
    }

    #[test]
    fn a_missing_or_wrong_token_is_refused_under_the_right_host() {
        let r = app()
            .check_teaching(&teaching(&[("authorization", "Bearer nope")]))
            .unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (401, "unauthorised"));
        assert!(r.message.contains("teaching needs the dashboard's token"));
        let mut h = teaching(&[]);
        h.remove(header::AUTHORIZATION);
        assert_eq!(app().authorised(&h, None).unwrap_err().status.as_u16(), 401);
        assert_eq!(app().authorised(&h, Some(TOKEN)), Ok(()));
        assert_eq!(
            app().authorised(&h, Some("x")).unwrap_err().status.as_u16(),
            401
        );
    }

    #[test]
    fn a_cross_site_request_is_refused_naming_its_cause() {
        // Origin and Host agree; the browser says the request comes from another site.
        let r = app()
            .check_teaching(&teaching(&[("sec-fetch-site", "cross-site")]))
            .unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (403, "cross_origin"));
        assert!(
            r.message.contains("Sec-Fetch-Site \"cross-site\"") && !r.message.contains("Origin"),
            "{}",
            r.message
        );
        // Another origin: the message names the origin needed and the one given.
        let r = app()
            .check_teaching(&teaching(&[("origin", "http://evil.example")]))
            .unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (403, "cross_origin"));
        assert!(
            r.message
                .contains("must be \"http://127.0.0.1:8080\", got \"http://evil.example\""),
            "{}",
            r.message
        );
        let mut h = teaching(&[]);
        h.remove(header::ORIGIN);
        let r = app().check_teaching(&h).unwrap_err();
        assert!(r.message.ends_with("got none"), "{}", r.message);
        let r = app()
            .check_teaching(&teaching(&[("content-type", "text/plain")]))
            .unwrap_err();
        assert_eq!((r.status.as_u16(), r.reason), (415, "malformed"));
        assert!(
            r.message.contains("got Content-Type \"text/plain\""),
            "{}",
            r.message
        );
    }

    #[test]
    fn tokens_compare_whole() {
        assert!(same("abc", "abc"));
        assert!(!same("abc", "abd") && !same("abc", "ab") && !same("", "a"));
    }
}
