//! Numbers as decimal text with a fixed number of decimals, byte for byte what `{:.N}`
//! writes, without the general float formatter (exact at any magnitude, and so several times
//! slower than a CSV row or a lockstep reply can afford): the trajectory CSV's twenty numbers
//! a row, and the ArduPilot JSON reply's nineteen a frame.

use std::io::Write;

/// Appends `x` with `DECIMALS` decimals (≤ 9), exactly as `format!("{x:.DECIMALS$}")` writes
/// it.
///
/// x·10^d is rounded to an integer when that is unambiguous: 10^d is exact in binary, so
/// fl(x·10^d) is within half an ulp of the true product, and when its fraction is further than
/// an ulp or so from ½ its rounding is the true product's. Ties within that, magnitudes above
/// 4e15 (where the product has no fraction left to look at), NaN and infinities go to the
/// formatter. The sign is kept as the formatter keeps it: −4e-7 and −0.0 print as `-0.000000`.
pub fn push_fixed<const DECIMALS: usize>(out: &mut Vec<u8>, x: f64) {
    let decimals = DECIMALS;
    const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
    let m = x.abs() * POW10[decimals];
    // NaN and infinities too (both fail `is_finite`).
    if !m.is_finite() || m >= 4.0e15 {
        let _ = write!(out, "{x:.decimals$}");
        return;
    }
    // Through i64, not u64: m < 4e15 < 2⁵³ fits either, and x86-64 converts between f64 and
    // i64 in one instruction, between f64 and u64 in a dozen (this was an eighth of a number).
    let whole = m as i64;
    let frac = m - whole as f64;
    if (frac - 0.5).abs() <= 4.0 * f64::EPSILON * m.max(1.0) {
        let _ = write!(out, "{x:.decimals$}");
        return;
    }
    let n = (if frac > 0.5 { whole + 1 } else { whole }) as u64;
    push_scaled::<DECIMALS>(out, n, x.is_sign_negative());
}

/// `n`·10^−decimals with exactly that many decimals (and a minus sign if asked). The
/// length is known before a digit is written (the integer part's digit count from its
/// logarithm), so the digits go left-aligned into a buffer of zeros, two at a time from the
/// right, and the buffer is appended whole and cut to length: no copy of a variable length
/// (a library call a number) and no padding loop (a row has twenty numbers; these were a
/// third of `simulate`'s run).
fn push_scaled<const DECIMALS: usize>(out: &mut Vec<u8>, n: u64, negative: bool) {
    // A constant: the divisions by 10^DECIMALS below are multiplications.
    let decimals = DECIMALS;
    let scale = POW10_U64[decimals];
    let (whole, fraction) = (n / scale, n % scale);
    let whole_digits = whole.checked_ilog10().map_or(1, |l| l as usize + 1);
    let len = usize::from(negative) + whole_digits + if decimals > 0 { decimals + 1 } else { 0 };
    // Longest: a sign, 20 digits, the point and 9 decimals.
    let mut buf = [b'0'; 32];
    let mut end = len;
    if decimals > 0 {
        digits_into(&mut buf, end, fraction);
        end -= decimals + 1;
        buf[end] = b'.';
    }
    digits_into(&mut buf, end, whole);
    if negative {
        buf[0] = b'-';
    }
    let start = out.len();
    out.extend_from_slice(&buf);
    out.truncate(start + len);
}

const POW10_U64: [u64; 10] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
];

/// "00" to "99".
const DIGIT_PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// Writes `n`'s significant digits so that they end just before `end` (nothing for 0: the
/// buffer's zeros are its digits and padding).
fn digits_into(buf: &mut [u8; 32], mut end: usize, mut n: u64) {
    while n >= 10 {
        let pair = (n % 100) as usize * 2;
        n /= 100;
        end -= 2;
        buf[end..end + 2].copy_from_slice(&DIGIT_PAIRS[pair..pair + 2]);
    }
    if n > 0 {
        buf[end - 1] = b'0' + n as u8;
    }
}

/// `t_us` as seconds with six decimals, exactly (t = 12.345678 s).
pub fn push_micros(out: &mut Vec<u8>, t_us: u64) {
    push_scaled::<6>(out, t_us, false);
}

#[cfg(test)]
mod tests {
    use super::{push_fixed, push_micros};

    #[test]
    fn microseconds_print_as_seconds_with_six_decimals() {
        for t in [
            0,
            1,
            999_999,
            1_000_000,
            12_345_678,
            3_600_000_001,
            u64::MAX / 3,
        ] {
            let mut out = Vec::new();
            push_micros(&mut out, t);
            let want = format!("{}.{:06}", t / 1_000_000, t % 1_000_000);
            assert_eq!(String::from_utf8(out).unwrap(), want);
        }
    }

    #[test]
    fn fixed_decimals_are_what_the_formatter_writes() {
        let mut cases = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            0.1234565,
            0.0000005,
            -0.0000004,
            -0.0000005,
            2.5e-7,
            123456.789012345,
            -98765.4321,
            1e9,
            1e15,
            1e300,
            -1e-300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1 + 0.2,
            294.520_67,
            1.0000005,
            2.0000015,
        ];
        // And a deterministic spread over magnitudes and signs, ties included (k/2·10⁻⁶).
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for k in 0..200_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mantissa = (x >> 11) as f64 / (1u64 << 53) as f64;
            let exponent = (x % 24) as i32 - 12;
            let sign = if x & 1 == 0 { 1.0 } else { -1.0 };
            cases.push(sign * mantissa * 10f64.powi(exponent));
            cases.push((k as f64 + 0.5) * 1e-6);
            cases.push(k as f64 * 1e-3 + 0.0005);
        }
        let mut out = Vec::new();
        for x in cases {
            for d in [0, 3, 6, 9] {
                out.clear();
                match d {
                    0 => push_fixed::<0>(&mut out, x),
                    3 => push_fixed::<3>(&mut out, x),
                    6 => push_fixed::<6>(&mut out, x),
                    _ => push_fixed::<9>(&mut out, x),
                }
                let text = String::from_utf8(out.clone()).unwrap();
                assert_eq!(text, format!("{x:.d$}"), "{x:e} with {d} decimals");
            }
        }
    }
}
