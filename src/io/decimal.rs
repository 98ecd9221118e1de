//! Exact decimal shift by one, so the 1-based `.pts` convention converts without rounding.
//!
//! `x_mem = x_file - 1` done in binary floating point loses low bits of small coordinates
//! (`1e-9 + 1 - 1 != 1e-9` in `f32`). Instead the decimal text is shifted by one exactly and only
//! then rounded once to `f32`, so reading gives the correctly rounded `x_file - 1` and
//! `read(write(s)) == s` holds bit for bit.

/// A finite decimal `(-1)^neg * digits * 10^exp`, `digits` most significant first.
#[derive(Debug, Clone, PartialEq)]
struct Decimal {
    neg: bool,
    digits: Vec<u8>,
    exp: i32,
}

/// Beyond this decimal exponent a number is either out of `f32` range or negligible next to 1.
const EXP_LIMIT: i32 = 80;

impl Decimal {
    /// Parses `[+-]digits[.digits][(e|E)[+-]digits]`; `None` for anything else (NaN, inf, hex).
    fn parse(text: &str) -> Option<Decimal> {
        let (neg, rest) = match text.as_bytes().first()? {
            b'-' => (true, &text[1..]),
            b'+' => (false, &text[1..]),
            _ => (false, text),
        };
        let (mantissa, exp_part) = match rest.find(['e', 'E']) {
            Some(i) => (&rest[..i], Some(&rest[i + 1..])),
            None => (rest, None),
        };
        let (int_part, frac_part) = match mantissa.find('.') {
            Some(i) => (&mantissa[..i], &mantissa[i + 1..]),
            None => (mantissa, ""),
        };
        if int_part.is_empty() && frac_part.is_empty() {
            return None;
        }
        let all_digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
        if !all_digits(int_part) || !all_digits(frac_part) {
            return None;
        }
        let mut exp: i64 = match exp_part {
            Some(e) => {
                let body = e.strip_prefix(['+', '-']).unwrap_or(e);
                if body.is_empty() || !all_digits(body) || body.len() > 9 {
                    return None;
                }
                e.parse::<i64>().ok()?
            }
            None => 0,
        };
        exp -= frac_part.len() as i64;
        let digits: Vec<u8> = int_part
            .bytes()
            .chain(frac_part.bytes())
            .map(|b| b - b'0')
            .collect();
        let mut d = Decimal {
            neg,
            digits,
            exp: exp.clamp(i32::MIN as i64 / 2, i32::MAX as i64 / 2) as i32,
        };
        d.normalise();
        Some(d)
    }

    /// Strips leading zeros and trailing zeros (moving them into the exponent).
    fn normalise(&mut self) {
        let lead = self.digits.iter().take_while(|&&d| d == 0).count();
        self.digits.drain(..lead);
        while self.digits.last() == Some(&0) {
            self.digits.pop();
            self.exp += 1;
        }
        if self.digits.is_empty() {
            self.neg = false;
            self.exp = 0;
        }
    }

    fn is_zero(&self) -> bool {
        self.digits.is_empty()
    }

    /// Magnitude digits aligned to exponent `exp` (which must be <= self.exp), least significant first.
    fn aligned_le(&self, exp: i32) -> Vec<u8> {
        let mut v: Vec<u8> = vec![0; (self.exp - exp) as usize];
        v.extend(self.digits.iter().rev());
        v
    }

    /// `self + k` for `k` in {+1, -1}, exactly.
    fn add_unit(&self, k_neg: bool) -> Decimal {
        let exp = self.exp.min(0);
        let a = self.aligned_le(exp);
        let one = Decimal {
            neg: k_neg,
            digits: vec![1],
            exp: 0,
        };
        let b = one.aligned_le(exp);
        let (mag, neg) = if self.neg == k_neg || self.is_zero() {
            (add_le(&a, &b), k_neg && (self.neg || self.is_zero()))
        } else if cmp_le(&a, &b) != std::cmp::Ordering::Less {
            (sub_le(&a, &b), self.neg)
        } else {
            (sub_le(&b, &a), k_neg)
        };
        let mut d = Decimal {
            neg,
            digits: mag.into_iter().rev().collect(),
            exp,
        };
        d.normalise();
        d
    }

    /// Plain positional notation, no exponent (what `f32::from_str` and humans read alike).
    fn to_plain(&self) -> String {
        if self.is_zero() {
            return "0".to_string();
        }
        let mut s = String::new();
        if self.neg {
            s.push('-');
        }
        let digits: String = self.digits.iter().map(|d| (b'0' + d) as char).collect();
        let n = digits.len() as i32;
        if self.exp >= 0 {
            s.push_str(&digits);
            s.push_str(&"0".repeat(self.exp as usize));
        } else if -self.exp < n {
            let split = (n + self.exp) as usize;
            s.push_str(&digits[..split]);
            s.push('.');
            s.push_str(&digits[split..]);
        } else {
            s.push_str("0.");
            s.push_str(&"0".repeat((-self.exp - n) as usize));
            s.push_str(&digits);
        }
        s
    }

    /// Decimal exponent of the leading digit (`floor(log10 |x|)`).
    fn magnitude(&self) -> i32 {
        self.exp + self.digits.len() as i32 - 1
    }
}

fn add_le(a: &[u8], b: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(a.len().max(b.len()) + 1);
    let mut carry = 0;
    for i in 0..a.len().max(b.len()) {
        let s = a.get(i).copied().unwrap_or(0) + b.get(i).copied().unwrap_or(0) + carry;
        out.push(s % 10);
        carry = s / 10;
    }
    if carry > 0 {
        out.push(carry);
    }
    out
}

/// `a - b` for `a >= b`.
fn sub_le(a: &[u8], b: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(a.len());
    let mut borrow = 0i8;
    for (i, &ai) in a.iter().enumerate() {
        let mut d = ai as i8 - b.get(i).copied().unwrap_or(0) as i8 - borrow;
        borrow = 0;
        if d < 0 {
            d += 10;
            borrow = 1;
        }
        out.push(d as u8);
    }
    out
}

fn cmp_le(a: &[u8], b: &[u8]) -> std::cmp::Ordering {
    let len = a.len().max(b.len());
    for i in (0..len).rev() {
        let (x, y) = (a.get(i).copied().unwrap_or(0), b.get(i).copied().unwrap_or(0));
        if x != y {
            return x.cmp(&y);
        }
    }
    std::cmp::Ordering::Equal
}

/// Parses a decimal number and returns it shifted by `-1` as the nearest `f32`
/// (file coordinate to memory coordinate). `None` when the text is not a finite decimal number
/// or the result does not fit in `f32`.
pub(crate) fn parse_minus_one(text: &str) -> Option<f32> {
    let d = Decimal::parse(text)?;
    let shifted = if d.is_zero() || d.magnitude() < -EXP_LIMIT {
        // Negligible next to 1: the correctly rounded result is -1 (or -1 + tiny, which rounds to -1).
        return Some(-1.0);
    } else if d.magnitude() > EXP_LIMIT {
        return None;
    } else {
        d.add_unit(true)
    };
    let v: f32 = shifted.to_plain().parse().ok()?;
    v.is_finite().then_some(v)
}

/// Formats `x + 1` exactly (memory coordinate to file coordinate) from the shortest decimal
/// that round-trips `x` as `f32`. `None` for NaN or infinity.
pub(crate) fn format_plus_one(x: f32) -> Option<String> {
    if !x.is_finite() {
        return None;
    }
    // `Display` for f32 prints the shortest round-trip digits in plain notation.
    let d = Decimal::parse(&format!("{x}"))?;
    Some(d.add_unit(false).to_plain())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shift_by_one_small_cases() {
        assert_eq!(format_plus_one(98.057).as_deref(), Some("99.057"));
        assert_eq!(format_plus_one(-0.5).as_deref(), Some("0.5"));
        assert_eq!(format_plus_one(-1.0).as_deref(), Some("0"));
        assert_eq!(format_plus_one(-3.25).as_deref(), Some("-2.25"));
        assert_eq!(format_plus_one(0.0).as_deref(), Some("1"));
        assert_eq!(format_plus_one(1e-9).as_deref(), Some("1.000000001"));
        assert_eq!(parse_minus_one("99.057"), Some(98.057));
        assert_eq!(parse_minus_one("1.5e2"), Some(149.0));
        assert_eq!(parse_minus_one("-2.25"), Some(-3.25));
        assert_eq!(parse_minus_one("0.5"), Some(-0.5));
        assert_eq!(parse_minus_one("1"), Some(0.0));
        assert_eq!(parse_minus_one("+10"), Some(9.0));
        assert_eq!(parse_minus_one(".5"), Some(-0.5));
        assert_eq!(parse_minus_one("1e-300"), Some(-1.0));
        for bad in [
            "nan", "NaN", "inf", "-inf", "", "-", "1.2.3", "1e", "0x10", "1,5", "1e99",
        ] {
            assert_eq!(parse_minus_one(bad), None, "{bad}");
        }
    }

    #[test]
    fn binary_shift_would_lose_bits_but_decimal_does_not() {
        let x = 1.0e-9f32;
        assert_ne!((x + 1.0) - 1.0, x);
        let text = format_plus_one(x).unwrap();
        assert_eq!(parse_minus_one(&text), Some(x));
    }
}
