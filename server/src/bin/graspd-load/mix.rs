//! The call mix: which RPCs the run sends and in what proportion (`ik=1,plan=0,policy=0`), and
//! the seeded draw that picks each call's RPC. Besides the three RPCs a mix may hold faults, for
//! soaks: `invalid` (malformed requests of every RPC), `oversized` (requests past the server's
//! limits) and `disconnect` (a PlanGrasps on a connection of its own, closed mid-call).

use std::fmt;
use std::str::FromStr;

/// An RPC the load generator sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Rpc {
    /// SolveIK, one target per call.
    SolveIk,
    /// PlanGrasps on a full depth frame.
    PlanGrasps,
    /// StepPolicy, one observation per call.
    StepPolicy,
    /// A malformed request (of any RPC) the server must refuse as the client's fault.
    Invalid,
    /// A request past one of the server's limits (IK batch, image pixels, message size).
    Oversized,
    /// A full-frame PlanGrasps on a connection of its own that the client closes mid-call.
    Disconnect,
}

/// How many kinds of call a mix has.
pub const KINDS: usize = 6;

impl Rpc {
    /// Every kind of call, in the order rows are printed.
    pub const ALL: [Self; KINDS] = [
        Self::SolveIk,
        Self::PlanGrasps,
        Self::StepPolicy,
        Self::Invalid,
        Self::Oversized,
        Self::Disconnect,
    ];

    /// The key of `--mix`.
    pub fn key(self) -> &'static str {
        match self {
            Self::SolveIk => "ik",
            Self::PlanGrasps => "plan",
            Self::StepPolicy => "policy",
            Self::Invalid => "invalid",
            Self::Oversized => "oversized",
            Self::Disconnect => "disconnect",
        }
    }

    /// Whether this kind is a fault a soak sends on purpose (its calls are meant to fail).
    pub fn is_fault(self) -> bool {
        matches!(self, Self::Invalid | Self::Oversized | Self::Disconnect)
    }

    /// The method's name in the service.
    pub fn method(self) -> &'static str {
        match self {
            Self::SolveIk => "SolveIK",
            Self::PlanGrasps => "PlanGrasps",
            Self::StepPolicy => "StepPolicy",
            Self::Invalid => "invalid",
            Self::Oversized => "oversized",
            Self::Disconnect => "disconnect",
        }
    }

    /// Position in [`Rpc::ALL`].
    pub fn index(self) -> usize {
        match self {
            Self::SolveIk => 0,
            Self::PlanGrasps => 1,
            Self::StepPolicy => 2,
            Self::Invalid => 3,
            Self::Oversized => 4,
            Self::Disconnect => 5,
        }
    }
}

/// Relative weights of the RPCs; at least one is positive.
#[derive(Debug, Clone, PartialEq)]
pub struct Mix {
    weights: [f64; KINDS],
}

impl Mix {
    /// The weight of `rpc`.
    pub fn weight(&self, rpc: Rpc) -> f64 {
        self.weights.get(rpc.index()).copied().unwrap_or(0.0)
    }

    /// Whether the run sends `rpc` at all.
    pub fn sends(&self, rpc: Rpc) -> bool {
        self.weight(rpc) > 0.0
    }

    /// The RPC of call `index` of a run seeded `seed`, drawn with probability proportional to
    /// its weight from a hash of both: every sender draws the same RPC for the same call, with
    /// no shared generator.
    pub fn pick(&self, seed: u64, index: u64) -> Rpc {
        let total: f64 = self.weights.iter().sum();
        let mut draw = unit(splitmix64(seed ^ splitmix64(index))) * total;
        let mut last = Rpc::SolveIk;
        for rpc in Rpc::ALL {
            let weight = self.weight(rpc);
            if weight <= 0.0 {
                continue;
            }
            last = rpc;
            if draw < weight {
                return rpc;
            }
            draw -= weight;
        }
        last
    }
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash of `x`.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The top 53 bits of `bits` as a number in [0, 1).
fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1_u64 << 53) as f64
}

impl fmt::Display for Mix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = Rpc::ALL
            .iter()
            .map(|&rpc| format!("{}={}", rpc.key(), self.weight(rpc)))
            .collect();
        f.write_str(&parts.join(","))
    }
}

impl FromStr for Mix {
    type Err = String;

    /// `key=weight` pairs separated by commas; keys `ik`, `plan`, `policy`, `invalid`,
    /// `oversized`, `disconnect`; missing keys weigh 0.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let mut weights = [0.0; KINDS];
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("`{part}` is not key=weight"))?;
            let rpc = Rpc::ALL
                .into_iter()
                .find(|rpc| rpc.key() == key.trim())
                .ok_or_else(|| {
                    format!(
                        "unknown call kind `{}` (ik, plan, policy, invalid, oversized, disconnect)",
                        key.trim()
                    )
                })?;
            let weight: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("weight of `{key}`: `{value}` is not a number"))?;
            if !(weight.is_finite() && weight >= 0.0) {
                return Err(format!("weight of `{key}` must be finite and not negative"));
            }
            if let Some(slot) = weights.get_mut(rpc.index()) {
                *slot = weight;
            }
        }
        if weights.iter().all(|&w| w <= 0.0) {
            return Err("every weight is 0: nothing to send".to_owned());
        }
        if Rpc::ALL
            .iter()
            .all(|rpc| rpc.is_fault() || weights.get(rpc.index()).is_none_or(|&w| w <= 0.0))
        {
            return Err("a mix of faults alone: give ik, plan or policy a weight too".to_owned());
        }
        Ok(Self { weights })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_weights_and_prints_them_back() {
        let mix: Mix = "ik=3, policy=1".parse().unwrap();
        assert_eq!(
            mix.to_string(),
            "ik=3,plan=0,policy=1,invalid=0,oversized=0,disconnect=0"
        );
        assert!(mix.sends(Rpc::SolveIk) && !mix.sends(Rpc::PlanGrasps));
    }

    #[test]
    fn refuses_bad_mixes() {
        for bad in [
            "",
            "ik=0",
            "ik",
            "grasp=1",
            "ik=-1",
            "ik=x",
            "ik=inf",
            "invalid=1,disconnect=1",
        ] {
            assert!(bad.parse::<Mix>().is_err(), "{bad}");
        }
    }

    #[test]
    fn draws_in_proportion_to_weights() {
        let mix: Mix = "ik=3,plan=0,policy=1".parse().unwrap();
        let mut counts = [0_u32; KINDS];
        for i in 0..40_000 {
            counts[mix.pick(7, i).index()] += 1;
        }
        let again: Vec<Rpc> = (0..100).map(|i| mix.pick(7, i)).collect();
        let reseeded: Vec<Rpc> = (0..100).map(|i| mix.pick(8, i)).collect();
        assert_eq!(again, (0..100).map(|i| mix.pick(7, i)).collect::<Vec<_>>());
        assert_ne!(again, reseeded);
        assert_eq!(counts[Rpc::PlanGrasps.index()], 0);
        let ik = f64::from(counts[Rpc::SolveIk.index()]) / 40_000.0;
        assert!((ik - 0.75).abs() < 0.01, "{ik}");
    }

    #[test]
    fn faults_are_drawn_beside_rpcs() {
        let mix: Mix = "ik=8,invalid=1,oversized=1".parse().unwrap();
        assert!(mix.sends(Rpc::Invalid) && !mix.sends(Rpc::Disconnect));
        let faults = (0..10_000).filter(|&i| mix.pick(3, i).is_fault()).count();
        assert!((1_700..2_300).contains(&faults), "{faults}");
        assert!(Rpc::ALL.iter().enumerate().all(|(i, rpc)| rpc.index() == i));
    }
}
