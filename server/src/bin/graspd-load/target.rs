//! The server under load, and the rule that keeps the generator on this machine: a target is a
//! loopback address (127.0.0.0/8, ::1, or the name `localhost`, taken as 127.0.0.1 without a
//! lookup) and a port. Anything else is refused before a connection is tried; a compose
//! deployment is reached through the port it publishes on loopback.

use std::fmt;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};

/// What the target is, as rows report it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    /// A server listening on loopback.
    Loopback,
    /// A compose deployment's balancer, published on loopback.
    Compose,
}

impl TargetKind {
    /// The row's `target` value.
    pub fn name(self) -> &'static str {
        match self {
            Self::Loopback => "loopback",
            Self::Compose => "compose",
        }
    }
}

/// A checked target: a loopback socket address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// Where to connect.
    pub addr: SocketAddr,
    /// Loopback server or compose balancer.
    pub kind: TargetKind,
}

impl Target {
    /// The URI the channel connects to.
    pub fn uri(&self) -> String {
        format!("http://{}", self.addr)
    }
}

/// Why a target was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TargetError {
    /// Not `host:port`.
    Malformed(String),
    /// A scheme other than `http://`.
    Scheme(String),
    /// A host that is not loopback.
    NotLoopback(String),
}

impl fmt::Display for TargetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Malformed(text) => write!(f, "`{text}` is not host:port"),
            Self::Scheme(text) => write!(f, "`{text}`: only plain http:// targets are served"),
            Self::NotLoopback(text) => write!(
                f,
                "`{text}` is not a loopback address: graspd-load only sends to 127.0.0.0/8, \
                 ::1 or localhost (a compose deployment through its port published on loopback)"
            ),
        }
    }
}

impl std::error::Error for TargetError {}

/// Parses `host:port` (optionally `http://host:port/`) and refuses any host but loopback.
pub fn parse(text: &str, kind: TargetKind) -> Result<Target, TargetError> {
    let trimmed = text.trim();
    let rest = match trimmed.split_once("://") {
        Some(("http", rest)) => rest,
        Some(_) => return Err(TargetError::Scheme(trimmed.to_owned())),
        None => trimmed,
    };
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    let malformed = || TargetError::Malformed(trimmed.to_owned());
    let addr = match rest.parse::<SocketAddr>() {
        Ok(addr) => addr,
        Err(_) => {
            let (host, port) = rest.rsplit_once(':').ok_or_else(malformed)?;
            let port: u16 = port.parse().map_err(|_| malformed())?;
            if host.eq_ignore_ascii_case("localhost") {
                SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port)
            } else if host.parse::<IpAddr>().is_ok() || host.contains(['[', ']']) {
                return Err(malformed());
            } else {
                return Err(TargetError::NotLoopback(trimmed.to_owned()));
            }
        }
    };
    if addr.port() == 0 {
        return Err(malformed());
    }
    if !addr.ip().to_canonical().is_loopback() {
        return Err(TargetError::NotLoopback(trimmed.to_owned()));
    }
    Ok(Target { addr, kind })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(text: &str) -> SocketAddr {
        parse(text, TargetKind::Loopback).unwrap().addr
    }

    #[test]
    fn loopback_targets_are_accepted() {
        assert_eq!(ok("127.0.0.1:50051"), "127.0.0.1:50051".parse().unwrap());
        assert_eq!(
            ok("http://127.0.0.1:50051/"),
            "127.0.0.1:50051".parse().unwrap()
        );
        assert_eq!(ok("127.3.2.1:80"), "127.3.2.1:80".parse().unwrap());
        assert_eq!(ok("localhost:8080"), "127.0.0.1:8080".parse().unwrap());
        assert_eq!(ok("[::1]:50051"), "[::1]:50051".parse().unwrap());
        assert_eq!(
            ok("[::ffff:127.0.0.1]:50051"),
            "[::ffff:127.0.0.1]:50051".parse().unwrap()
        );
    }

    #[test]
    fn anything_off_this_machine_is_refused() {
        for text in [
            "10.0.0.1:50051",
            "192.168.1.2:50051",
            "172.16.0.1:50051",
            "8.8.8.8:443",
            "0.0.0.0:50051",
            "[::]:50051",
            "[2001:db8::1]:50051",
            "example.com:50051",
            "localhost.example.com:50051",
            "graspd:50051",
        ] {
            assert!(
                matches!(
                    parse(text, TargetKind::Compose),
                    Err(TargetError::NotLoopback(_))
                ),
                "{text}"
            );
        }
    }

    #[test]
    fn malformed_targets_are_refused() {
        for text in [
            "127.0.0.1",
            "127.0.0.1:x",
            "127.0.0.1:0",
            ":50051",
            "::1:50051",
        ] {
            assert!(parse(text, TargetKind::Loopback).is_err(), "{text}");
        }
        assert!(matches!(
            parse("https://127.0.0.1:443", TargetKind::Loopback),
            Err(TargetError::Scheme(_))
        ));
    }
}
