//! How one scheduled call ended, and the error class it is counted under: the gRPC status code's
//! canonical name (`UNAVAILABLE`, `RESOURCE_EXHAUSTED`, …), `DEADLINE_EXCEEDED` for a call the
//! client gave up on, and two classes of the generator's own: `IN_FLIGHT_CAP` for a call not sent
//! because `--max-in-flight` calls were already out, `UNFINISHED` for one still out when the
//! drain timeout ended the run, `DISCONNECTED` for a `disconnect` fault whose connection the
//! client closed before an answer came. No scheduled call goes uncounted.

use tonic::Code;

/// A call not sent because the in-flight cap was reached.
pub const IN_FLIGHT_CAP: &str = "IN_FLIGHT_CAP";
/// A call still in flight when the drain timeout ran out.
pub const UNFINISHED: &str = "UNFINISHED";
/// A `disconnect` fault: the client closed its connection before the answer came, as meant.
pub const DISCONNECTED: &str = "DISCONNECTED";

/// The end of one scheduled call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Answered with OK.
    Ok,
    /// Answered (or failed in the transport) with this status code.
    Status(Code),
    /// The client's deadline passed first.
    TimedOut,
    /// Never sent: the in-flight cap was reached.
    NotSent,
    /// Sent, and still out when the run ended.
    Unfinished,
    /// Sent on a connection of its own that the client closed before the answer.
    Disconnected,
}

impl Outcome {
    /// The error class, or `None` for a success.
    pub fn error_class(self) -> Option<&'static str> {
        match self {
            Self::Ok | Self::Status(Code::Ok) => None,
            Self::Status(code) => Some(code_name(code)),
            Self::TimedOut => Some(code_name(Code::DeadlineExceeded)),
            Self::NotSent => Some(IN_FLIGHT_CAP),
            Self::Unfinished => Some(UNFINISHED),
            Self::Disconnected => Some(DISCONNECTED),
        }
    }
}

/// The canonical name of a status code, as gRPC's specification spells it (the server's
/// metrics use the same).
pub use graspd::rpc::call::code_name;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn successes_have_no_class() {
        assert_eq!(Outcome::Ok.error_class(), None);
        assert_eq!(Outcome::Status(Code::Ok).error_class(), None);
    }

    #[test]
    fn errors_are_classed_by_canonical_code_name() {
        assert_eq!(
            Outcome::Status(Code::ResourceExhausted).error_class(),
            Some("RESOURCE_EXHAUSTED")
        );
        assert_eq!(
            Outcome::Status(Code::Unavailable).error_class(),
            Some("UNAVAILABLE")
        );
        assert_eq!(Outcome::TimedOut.error_class(), Some("DEADLINE_EXCEEDED"));
        assert_eq!(Outcome::NotSent.error_class(), Some(IN_FLIGHT_CAP));
        assert_eq!(Outcome::Unfinished.error_class(), Some(UNFINISHED));
        assert_eq!(Outcome::Disconnected.error_class(), Some(DISCONNECTED));
    }

    #[test]
    fn every_code_has_a_distinct_name() {
        let names: std::collections::BTreeSet<_> =
            (0..17).map(|i| code_name(Code::from_i32(i))).collect();
        assert_eq!(names.len(), 17);
        assert!(
            names
                .iter()
                .all(|n| n.chars().all(|c| c.is_ascii_uppercase() || c == '_'))
        );
    }
}
