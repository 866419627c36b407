//! Scalar helpers of SPEC §0: the signed power ⌊x⌉^α and the sign function.

/// `sign(x)`: −1, 0 or +1 (0 at 0, as the sliding-mode laws need a defined value there).
#[inline]
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Signed power ⌊x⌉^α = |x|^α·sign(x), with ⌊x⌉^0 = sign(x) (SPEC §0).
#[inline]
pub fn sig(x: f64, alpha: f64) -> f64 {
    if alpha == 0.0 {
        sign(x)
    } else {
        x.abs().powf(alpha) * sign(x)
    }
}

/// `|x|^alpha` for alpha > 0 (safe at x = 0).
#[inline]
pub fn abs_pow(x: f64, alpha: f64) -> f64 {
    x.abs().powf(alpha)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn sig_is_odd_and_matches_abs(x in -1e3f64..1e3, a in 0.0f64..3.0) {
            prop_assert_eq!(sig(-x, a), -sig(x, a));
            let expect = if a == 0.0 { if x == 0.0 { 0.0 } else { 1.0 } } else { x.abs().powf(a) };
            prop_assert!((sig(x, a).abs() - expect).abs() < 1e-12 * (1.0 + expect));
        }

        #[test]
        fn sig_derivative_is_alpha_abs_pow(x in 0.01f64..10.0, a in 0.1f64..3.0) {
            // d/dx ⌊x⌉^α = α|x|^(α−1): central difference
            let h = 1e-6 * x;
            let fd = (sig(x + h, a) - sig(x - h, a)) / (2.0 * h);
            let an = a * abs_pow(x, a - 1.0);
            prop_assert!((fd - an).abs() < 1e-5 * (1.0 + an.abs()));
        }
    }

    #[test]
    fn sig_zero_power_is_sign() {
        assert_eq!(sig(3.0, 0.0), 1.0);
        assert_eq!(sig(-3.0, 0.0), -1.0);
        assert_eq!(sig(0.0, 0.0), 0.0);
        assert_eq!(sig(0.0, 0.5), 0.0);
    }
}
