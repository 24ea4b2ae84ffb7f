//! Who may use the console: every request and stream carries the run's token (the `token`
//! query parameter or `Authorization: Bearer`), and a POST or a stream opened from a page
//! comes from the console's own origin.

use axum::http::{header, HeaderMap};

/// A fresh random token: 128 bits, as 32 hex digits.
pub fn new_token() -> String {
    let bits: u128 = rand::random();
    format!("{bits:032x}")
}

/// True when `given` is `token` (compared in constant time).
pub fn token_matches(token: &str, given: &str) -> bool {
    let (a, b) = (token.as_bytes(), given.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// The token a request carries: `?token=` or `Authorization: Bearer`.
pub fn token_of(query: Option<&str>, headers: &HeaderMap) -> Option<String> {
    let from_query = query.and_then(|q| {
        q.split('&').find_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            (k == "token").then(|| v.to_string())
        })
    });
    from_query.or_else(|| {
        headers
            .get(header::AUTHORIZATION)?
            .to_str()
            .ok()?
            .strip_prefix("Bearer ")
            .map(str::to_string)
    })
}

/// True when the request's `Origin` (if it has one: browsers always send it on a POST and a
/// WebSocket) is the console's own, `http://` and the `Host` it asked for.
pub fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return true;
    };
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
    match (origin.to_str().ok(), host) {
        (Some(o), Some(h)) => o == format!("http://{h}"),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn tokens_are_fresh_and_compared_whole() {
        let t = new_token();
        assert_eq!(t.len(), 32);
        assert_ne!(t, new_token());
        assert!(token_matches(&t, &t.clone()));
        assert!(!token_matches(&t, &t[..31]));
        assert!(!token_matches(&t, ""));
    }

    #[test]
    fn the_token_comes_from_the_query_or_the_bearer_header() {
        let mut h = HeaderMap::new();
        assert_eq!(token_of(Some("a=1&token=xy"), &h).as_deref(), Some("xy"));
        assert_eq!(token_of(Some("a=1"), &h), None);
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer zz"));
        assert_eq!(token_of(None, &h).as_deref(), Some("zz"));
    }

    #[test]
    fn only_the_consoles_own_origin_may_post() {
        let mut h = HeaderMap::new();
        h.insert(header::HOST, HeaderValue::from_static("127.0.0.1:8640"));
        assert!(same_origin(&h));
        h.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://127.0.0.1:8640"),
        );
        assert!(same_origin(&h));
        h.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://evil.example"),
        );
        assert!(!same_origin(&h));
    }
}
