//! One sample of a run's trace, and the trace fingerprint `trace_sha256`: SHA-256 over the
//! little-endian IEEE-754 bytes of (t, X, Y, θ, u, r, τ_u, τ_r) of every sample in order. The
//! in-process simulator and the three-process rig compute it the same way, so equal hashes mean
//! bit-identical trajectories.

use sha2::{Digest, Sha256};

/// One controller sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    /// Reference position x_d [m].
    pub xd_m: [f64; 2],
    /// Plant state z_k = [X, Y, θ, u, r] at the sample.
    pub z: [f64; 5],
    /// Wheel torques [τ_L, τ_R] applied over [t_k, t_k+1) [N·m].
    pub tau_wheel_nm: [f64; 2],
    /// [τ_u, τ_r] = [τ_L + τ_R, τ_L − τ_R] [N·m].
    pub tau_body_nm: [f64; 2],
    /// Sliding variable per channel.
    pub sigma: [f64; 2],
    /// PPF half-width P(t) [m].
    pub p_m: f64,
}

impl Sample {
    /// Position error e = (X, Y) − x_d.
    pub fn error_m(&self) -> [f64; 2] {
        [self.z[0] - self.xd_m[0], self.z[1] - self.xd_m[1]]
    }
}

/// Incremental `trace_sha256`.
#[derive(Clone, Default)]
pub struct TraceHasher {
    h: Sha256,
    n: u64,
}

impl TraceHasher {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn update(&mut self, s: &Sample) {
        let mut buf = [0u8; 64];
        let vals = [s.t_s, s.z[0], s.z[1], s.z[2], s.z[3], s.z[4], s.tau_body_nm[0], s.tau_body_nm[1]];
        for (i, v) in vals.iter().enumerate() {
            buf[i * 8..i * 8 + 8].copy_from_slice(&v.to_le_bytes());
        }
        self.h.update(buf);
        self.n += 1;
    }

    pub fn samples(&self) -> u64 {
        self.n
    }

    pub fn finish_hex(self) -> String {
        self.h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// `trace_sha256` of a whole trace.
pub fn trace_sha256(samples: &[Sample]) -> String {
    let mut h = TraceHasher::new();
    samples.iter().for_each(|s| h.update(s));
    h.finish_hex()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The byte layout is the documented one: against a hash over an independently built buffer.
    #[test]
    fn hash_is_over_le_bytes_of_the_eight_fields() {
        let s = Sample { t_s: 0.5, z: [1.0, 2.0, 3.0, 4.0, 5.0], tau_body_nm: [6.0, 7.0], ..Default::default() };
        let mut bytes = Vec::new();
        for v in [0.5f64, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let expect: String = Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(trace_sha256(&[s]), expect);
        // a field outside the eight does not change it
        let mut s2 = s;
        s2.sigma = [9.0, 9.0];
        assert_eq!(trace_sha256(&[s2]), expect);
    }
}
