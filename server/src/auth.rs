//! Bearer-token identity: the token file (one token a line, `#` comments), its reload on SIGHUP,
//! and the tower layer that refuses a call without a known `authorization: Bearer <token>` with
//! UNAUTHENTICATED (health and reflection stay open), counting each refusal in
//! `graspd_rpc_unauthenticated_total{method,reason}`.
//!
//! Tokens are compared in constant time and never logged or echoed back.

use std::convert::Infallible;
use std::fmt;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, PoisonError, RwLock};
use std::task::{Context, Poll};

use tonic::Status;
use tonic::body::Body;
use tower::{Layer, Service};

/// Metric: calls refused for a missing, malformed or unknown token, by method and reason.
pub const UNAUTHENTICATED_TOTAL: &str = "graspd_rpc_unauthenticated_total";
/// Metric: reloads of the token file, by result (`ok`, `error`).
pub const TOKEN_RELOADS_TOTAL: &str = "graspd_auth_token_reloads_total";
/// Metric: tokens accepted now.
pub const TOKENS: &str = "graspd_auth_tokens";

/// Methods served without a token: a load balancer's health probe and API discovery.
const OPEN_PREFIXES: [&str; 3] = [
    "/grpc.health.v1.Health/",
    "/grpc.reflection.v1.ServerReflection/",
    "/grpc.reflection.v1alpha.ServerReflection/",
];

/// Whether `path` (`/package.Service/Method`) is served without a token.
pub fn is_open(path: &str) -> bool {
    OPEN_PREFIXES.iter().any(|prefix| path.starts_with(prefix))
}

/// A token file that cannot be used, with the path and the reason (never a token).
#[derive(Debug, thiserror::Error)]
pub enum TokenFileError {
    /// The file could not be read.
    #[error("cannot read tokens_file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A line is not a token.
    #[error("tokens_file {path} line {line}: {problem}")]
    Line {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What is wrong with it.
        problem: &'static str,
    },
}

/// One accepted token. Its `Debug` form hides it.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(Vec<u8>);

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Token(<{} bytes>)", self.0.len())
    }
}

/// Parses the text of a token file: one token a line, surrounding whitespace trimmed; blank
/// lines and lines starting with `#` are skipped. A token is visible ASCII without spaces (what
/// an `authorization` header can carry). Errors name the line as `(line, problem)`.
pub fn parse_tokens(text: &str) -> Result<Vec<Token>, (usize, &'static str)> {
    let mut tokens = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line_no = index + 1;
        let token = line.trim();
        if token.is_empty() || token.starts_with('#') {
            continue;
        }
        if token.chars().any(char::is_whitespace) {
            return Err((line_no, "a token may not contain whitespace"));
        }
        if !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err((line_no, "a token must be visible ASCII characters"));
        }
        tokens.push(Token(token.as_bytes().to_vec()));
    }
    Ok(tokens)
}

/// Reads and parses a token file.
pub fn read_token_file(path: &Path) -> Result<Vec<Token>, TokenFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| TokenFileError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_tokens(&text).map_err(|(line, problem)| TokenFileError::Line {
        path: path.to_owned(),
        line,
        problem,
    })
}

/// Equality of two byte strings in time that depends on their lengths only, not on where
/// they differ.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = u8::from(a.len() != b.len());
    for i in 0..a.len().max(b.len()) {
        let x = a.get(i).copied().unwrap_or(0);
        let y = b.get(i).copied().unwrap_or(0);
        diff |= std::hint::black_box(x ^ y);
    }
    diff == 0
}

/// The tokens accepted now, read from a file and replaced on [`TokenStore::reload`].
#[derive(Debug)]
pub struct TokenStore {
    path: PathBuf,
    tokens: RwLock<Arc<Vec<Token>>>,
}

impl TokenStore {
    /// Reads `path`; an unreadable or invalid file is an error (the server refuses to start).
    pub fn load(path: &Path) -> Result<Self, TokenFileError> {
        let tokens = read_token_file(path)?;
        Ok(Self {
            path: path.to_owned(),
            tokens: RwLock::new(Arc::new(tokens)),
        })
    }

    /// The token file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How many tokens are accepted now.
    pub fn len(&self) -> usize {
        self.current().len()
    }

    /// Whether no token is accepted (every call but health and reflection is refused).
    pub fn is_empty(&self) -> bool {
        self.current().is_empty()
    }

    /// Reads the file again and accepts its tokens from now on; returns how many. When the
    /// file cannot be read or parsed, the tokens accepted so far stay and the error is returned.
    pub fn reload(&self) -> Result<usize, TokenFileError> {
        match read_token_file(&self.path) {
            Ok(tokens) => {
                let count = tokens.len();
                *self.tokens.write().unwrap_or_else(PoisonError::into_inner) = Arc::new(tokens);
                metrics::gauge!(TOKENS).set(count as f64);
                metrics::counter!(TOKEN_RELOADS_TOTAL, "result" => "ok").increment(1);
                Ok(count)
            }
            Err(err) => {
                metrics::counter!(TOKEN_RELOADS_TOTAL, "result" => "error").increment(1);
                Err(err)
            }
        }
    }

    /// [`TokenStore::reload`], logged: what a SIGHUP does.
    pub fn reload_logged(&self) {
        match self.reload() {
            Ok(count) => tracing::info!(
                tokens = count,
                path = %self.path.display(),
                "tokens reloaded"
            ),
            Err(err) => {
                tracing::error!(%err, "tokens not reloaded: the previous tokens stay accepted");
            }
        }
    }

    /// Whether `candidate` is one of the accepted tokens. Every token is compared, each in
    /// constant time.
    pub fn accepts(&self, candidate: &[u8]) -> bool {
        self.current().iter().fold(false, |found, token| {
            found | constant_time_eq(&token.0, candidate)
        })
    }

    fn current(&self) -> Arc<Vec<Token>> {
        Arc::clone(&self.tokens.read().unwrap_or_else(PoisonError::into_inner))
    }
}

/// Why a call was refused: the `reason` label of [`UNAUTHENTICATED_TOTAL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No `authorization` header.
    Missing,
    /// An `authorization` header that is not `Bearer <token>`.
    Malformed,
    /// A bearer token that is not in the token file.
    Unknown,
}

impl Refusal {
    /// The metric label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Missing => "missing",
            Self::Malformed => "malformed",
            Self::Unknown => "unknown",
        }
    }

    /// The UNAUTHENTICATED status the client sees.
    pub fn status(self) -> Status {
        Status::unauthenticated(match self {
            Self::Missing => "missing bearer token: send `authorization: Bearer <token>`",
            Self::Malformed => "malformed authorization header: expected `Bearer <token>`",
            Self::Unknown => "unknown token",
        })
    }
}

/// Checks the `authorization` header of a call against `store`.
pub fn check(headers: &http::HeaderMap, store: &TokenStore) -> Result<(), Refusal> {
    let Some(value) = headers.get(http::header::AUTHORIZATION) else {
        return Err(Refusal::Missing);
    };
    let value = value.as_bytes();
    let (scheme, token) = match value.iter().position(|&b| b == b' ') {
        Some(space) => (
            value.get(..space).unwrap_or_default(),
            value.get(space + 1..).unwrap_or_default(),
        ),
        None => return Err(Refusal::Malformed),
    };
    let token = token.trim_ascii();
    if !scheme.eq_ignore_ascii_case(b"bearer") || token.is_empty() {
        return Err(Refusal::Malformed);
    }
    if store.accepts(token) {
        Ok(())
    } else {
        Err(Refusal::Unknown)
    }
}

/// A tower layer requiring a bearer token from [`TokenStore`] on every method but health and
/// reflection. Placed inside the call layer, so refusals are counted in
/// `graspd_rpc_requests_total{code="UNAUTHENTICATED"}` too.
#[derive(Debug, Clone)]
pub struct AuthLayer {
    store: Option<Arc<TokenStore>>,
}

impl AuthLayer {
    /// Checks tokens against `store`; with `None`, lets every call through.
    pub fn new(store: Option<Arc<TokenStore>>) -> Self {
        Self { store }
    }
}

impl<S> Layer<S> for AuthLayer {
    type Service = AuthService<S>;

    fn layer(&self, inner: S) -> Self::Service {
        AuthService {
            inner,
            store: self.store.clone(),
        }
    }
}

/// The service [`AuthLayer`] wraps around the router.
#[derive(Debug, Clone)]
pub struct AuthService<S> {
    inner: S,
    store: Option<Arc<TokenStore>>,
}

impl<S, B> Service<http::Request<B>> for AuthService<S>
where
    S: Service<http::Request<B>, Response = http::Response<Body>, Error = Infallible>,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Infallible>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<B>) -> Self::Future {
        let refusal = match &self.store {
            Some(store) if !is_open(request.uri().path()) => check(request.headers(), store).err(),
            _ => None,
        };
        match refusal {
            None => Box::pin(self.inner.call(request)),
            Some(refusal) => {
                let method = request.uri().path().trim_start_matches('/').to_owned();
                metrics::counter!(UNAUTHENTICATED_TOTAL, "method" => method, "reason" => refusal.label())
                    .increment(1);
                Box::pin(std::future::ready(Ok(refusal.status().into_http())))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store(text: &str) -> (tempfile::TempDir, TokenStore) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens");
        std::fs::write(&path, text).unwrap();
        let store = TokenStore::load(&path).unwrap();
        (dir, store)
    }

    fn headers(value: Option<&str>) -> http::HeaderMap {
        let mut headers = http::HeaderMap::new();
        if let Some(value) = value {
            headers.insert(
                http::header::AUTHORIZATION,
                http::HeaderValue::from_str(value).unwrap(),
            );
        }
        headers
    }

    #[test]
    fn token_file_skips_comments_and_blank_lines() {
        let tokens = parse_tokens("# robots of cell 3\n\n  alpha-1  \n#beta\nbeta.2\r\n").unwrap();
        assert_eq!(
            tokens,
            vec![Token(b"alpha-1".to_vec()), Token(b"beta.2".to_vec())]
        );
        assert!(parse_tokens("").unwrap().is_empty());
        assert!(parse_tokens("# nothing yet\n\n").unwrap().is_empty());
    }

    #[test]
    fn token_file_errors_name_the_line_not_the_token() {
        assert_eq!(
            parse_tokens("ok\nsecret with space\n"),
            Err((2, "a token may not contain whitespace"))
        );
        assert_eq!(
            parse_tokens("# c\n\nsécret\n"),
            Err((3, "a token must be visible ASCII characters"))
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens");
        std::fs::write(&path, "secret with space").unwrap();
        let err = read_token_file(&path).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("tokens"), "{err}");
        assert!(!err.contains("secret"), "{err}");
        let missing = read_token_file(&dir.path().join("absent")).unwrap_err();
        assert!(missing.to_string().contains("absent"), "{missing}");
    }

    #[test]
    fn constant_time_eq_is_equality() {
        assert!(constant_time_eq(b"", b""));
        assert!(constant_time_eq(b"token", b"token"));
        assert!(!constant_time_eq(b"token", b"tokem"));
        assert!(!constant_time_eq(b"token", b"Token"));
        assert!(!constant_time_eq(b"token", b"token2"));
        assert!(!constant_time_eq(b"token2", b"token"));
        assert!(!constant_time_eq(b"", b"t"));
        // A prefix padded with the zeros the shorter side reads as is still different.
        assert!(!constant_time_eq(b"ab", b"ab\0"));
    }

    #[test]
    fn token_debug_hides_the_token() {
        let shown = format!("{:?}", Token(b"hunter2".to_vec()));
        assert!(!shown.contains("hunter2"), "{shown}");
    }

    #[test]
    fn checks_the_bearer_header() {
        let (_dir, store) = store("alpha\nbeta\n");
        assert_eq!(store.len(), 2);
        assert_eq!(check(&headers(Some("Bearer alpha")), &store), Ok(()));
        assert_eq!(check(&headers(Some("bearer beta")), &store), Ok(()));
        assert_eq!(check(&headers(None), &store), Err(Refusal::Missing));
        assert_eq!(
            check(&headers(Some("Bearer gamma")), &store),
            Err(Refusal::Unknown)
        );
        assert_eq!(
            check(&headers(Some("Bearer alph")), &store),
            Err(Refusal::Unknown)
        );
        for malformed in ["alpha", "Basic alpha", "Bearer ", "Bearer"] {
            assert_eq!(
                check(&headers(Some(malformed)), &store),
                Err(Refusal::Malformed),
                "{malformed}"
            );
        }
    }

    #[test]
    fn empty_file_refuses_every_token() {
        let (_dir, store) = store("# no clients yet\n");
        assert!(store.is_empty());
        assert_eq!(
            check(&headers(Some("Bearer anything")), &store),
            Err(Refusal::Unknown)
        );
    }

    #[test]
    fn reload_replaces_tokens_and_keeps_them_on_error() {
        let (_dir, store) = store("old\n");
        std::fs::write(store.path(), "new-1\nnew-2\n").unwrap();
        assert_eq!(store.reload().unwrap(), 2);
        assert!(!store.accepts(b"old"));
        assert!(store.accepts(b"new-1") && store.accepts(b"new-2"));
        std::fs::write(store.path(), "new-3\nbroken token\n").unwrap();
        let err = store.reload().unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        assert!(store.accepts(b"new-1") && !store.accepts(b"new-3"));
        let path = store.path().to_owned();
        std::fs::remove_file(&path).unwrap();
        assert!(store.reload().is_err());
        assert!(store.accepts(b"new-2"));
    }

    #[test]
    fn health_and_reflection_are_open() {
        assert!(is_open("/grpc.health.v1.Health/Check"));
        assert!(is_open("/grpc.health.v1.Health/Watch"));
        assert!(is_open(
            "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"
        ));
        assert!(is_open(
            "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo"
        ));
        assert!(!is_open("/graspd.v1.GraspPlanner/ListModels"));
        assert!(!is_open("/grpc.health.v1.HealthX/Check"));
    }
}
