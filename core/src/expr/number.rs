use num_rational::Ratio;
use num_traits::{One, Signed, ToPrimitive, Zero};
use std::fmt;
use std::str::FromStr;

/// An exact rational constant of the expression language.
///
/// Decimal literals are read exactly (`0.1` is 1/10), so symbolic cancellation is exact.
/// Arithmetic is checked: an overflow is reported, never wrapped.
///
/// ```
/// use gearforge_core::expr::Number;
/// let n: Number = "2.5e-1".parse().unwrap();
/// assert_eq!(n.to_f64(), 0.25);
/// assert_eq!(n.to_string(), "0.25");
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Number(pub Ratio<i128>);

impl Number {
    /// The integer `n`.
    pub fn int(n: i128) -> Self {
        Number(Ratio::from_integer(n))
    }
    /// Zero.
    pub fn zero() -> Self {
        Number(Ratio::zero())
    }
    /// One.
    pub fn one() -> Self {
        Number(Ratio::one())
    }
    /// Whether this is zero.
    pub fn is_zero(&self) -> bool {
        self.0.is_zero()
    }
    /// Whether this is one.
    pub fn is_one(&self) -> bool {
        self.0.is_one()
    }
    /// Whether this is negative.
    pub fn is_negative(&self) -> bool {
        self.0.is_negative()
    }
    /// The nearest f64.
    pub fn to_f64(&self) -> f64 {
        // Ratio<i128>::to_f64 rounds correctly for values in range.
        self.0.to_f64().unwrap_or(f64::NAN)
    }
    /// The value as an integer, if it is one.
    pub fn to_integer(&self) -> Option<i128> {
        self.0.is_integer().then(|| *self.0.numer())
    }
    /// `self + o`, or `None` on overflow.
    pub fn checked_add(&self, o: &Number) -> Option<Number> {
        num_traits::CheckedAdd::checked_add(&self.0, &o.0).map(Number)
    }
    /// `self - o`, or `None` on overflow.
    pub fn checked_sub(&self, o: &Number) -> Option<Number> {
        num_traits::CheckedSub::checked_sub(&self.0, &o.0).map(Number)
    }
    /// `self * o`, or `None` on overflow.
    pub fn checked_mul(&self, o: &Number) -> Option<Number> {
        num_traits::CheckedMul::checked_mul(&self.0, &o.0).map(Number)
    }
    /// `self / o`, or `None` on overflow or division by zero.
    pub fn checked_div(&self, o: &Number) -> Option<Number> {
        if o.is_zero() {
            return None;
        }
        num_traits::CheckedDiv::checked_div(&self.0, &o.0).map(Number)
    }
    /// `|self|` (`self` itself in the one case |self| overflows, i128::MIN / 1).
    pub fn abs(&self) -> Number {
        if self.is_negative() {
            self.checked_neg().unwrap_or(*self)
        } else {
            *self
        }
    }
    /// `-self`, or `None` on overflow.
    pub fn checked_neg(&self) -> Option<Number> {
        Number::zero().checked_sub(self)
    }
    /// `self^e` for an integer exponent, or `None` on overflow or `0^negative`.
    pub fn checked_powi(&self, e: i32) -> Option<Number> {
        let mut acc = Number::one();
        for _ in 0..e.unsigned_abs() {
            acc = acc.checked_mul(self)?;
        }
        if e < 0 {
            Number::one().checked_div(&acc)
        } else {
            Some(acc)
        }
    }
    /// Whether the value has a finite decimal expansion (denominator 2^a 5^b).
    /// Whether it prints as `p/q`: neither an integer nor an exact decimal.
    pub fn is_fraction(&self) -> bool {
        !self.0.is_integer() && !self.is_decimal()
    }
    fn is_decimal(&self) -> bool {
        let mut d = *self.0.denom();
        while d % 2 == 0 {
            d /= 2;
        }
        while d % 5 == 0 {
            d /= 5;
        }
        d == 1
    }
}

impl fmt::Display for Number {
    /// Prints an exact decimal (`0.25`, `-3`, `1250`) when the value has one, else `p/q`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_integer() {
            return write!(f, "{}", self.0.numer());
        }
        if !self.is_decimal() {
            return write!(f, "{}/{}", self.0.numer(), self.0.denom());
        }
        let neg = self.0.is_negative();
        let mut num = self.0.numer().unsigned_abs();
        let den = self.0.denom().unsigned_abs();
        let int = num / den;
        num %= den;
        let mut digits = String::new();
        while num != 0 {
            // num < den <= i128::MAX, so num * 10 fits in u128.
            num *= 10;
            digits.push(char::from(b'0' + (num / den) as u8));
            num %= den;
        }
        write!(f, "{}{}.{}", if neg { "-" } else { "" }, int, digits)
    }
}

/// Why a numeric literal could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NumberError(pub String);

impl FromStr for Number {
    type Err = NumberError;
    /// Reads `12`, `0.25`, `.5`, `1e-4`, `2.5E+3` exactly, and `p/q` (what `Display` prints).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || NumberError(format!("`{s}` is not a number"));
        let range = || NumberError(format!("`{s}` is out of the exact range of numbers"));
        if let Some((p, q)) = s.split_once('/') {
            let p: i128 = p.parse().map_err(|_| err())?;
            let q: i128 = q.parse().map_err(|_| err())?;
            if q == 0 {
                return Err(err());
            }
            return Ok(Number(Ratio::new(p, q)));
        }
        let (neg, body) = match s.strip_prefix('-') {
            Some(rest) => (true, rest),
            None => (false, s),
        };
        let (mantissa, exp) = match body.find(['e', 'E']) {
            Some(i) => {
                let e: i32 = body[i + 1..].parse().map_err(|_| err())?;
                (&body[..i], e)
            }
            None => (body, 0),
        };
        let (int_part, frac_part) = mantissa.split_once('.').unwrap_or((mantissa, ""));
        if (int_part.is_empty() && frac_part.is_empty())
            || !int_part.bytes().all(|b| b.is_ascii_digit())
            || !frac_part.bytes().all(|b| b.is_ascii_digit())
        {
            return Err(err());
        }
        let mut value = Number::zero();
        let ten = Number::int(10);
        for b in int_part.bytes().chain(frac_part.bytes()) {
            let digit = Number::int(i128::from(b - b'0'));
            value = value
                .checked_mul(&ten)
                .and_then(|v| v.checked_add(&digit))
                .ok_or_else(range)?;
        }
        let frac_len = i32::try_from(frac_part.len()).map_err(|_| range())?;
        let scale = ten
            .checked_powi(exp.checked_sub(frac_len).ok_or_else(range)?)
            .ok_or_else(range)?;
        value = value.checked_mul(&scale).ok_or_else(range)?;
        if neg {
            value = value.checked_neg().ok_or_else(range)?;
        }
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_are_exact() {
        let table = [
            ("0", "0"),
            ("12", "12"),
            ("0.1", "0.1"),
            (".5", "0.5"),
            ("1e-4", "0.0001"),
            ("2.5E+3", "2500"),
            ("1/3", "1/3"),
            ("-0.75", "-0.75"),
        ];
        for (input, printed) in table {
            let n: Number = input.parse().unwrap();
            assert_eq!(n.to_string(), printed, "{input}");
            assert_eq!(n.to_string().parse::<Number>().unwrap(), n, "{input}");
        }
        let tenth: Number = "0.1".parse().unwrap();
        assert_eq!(tenth.checked_mul(&Number::int(10)), Some(Number::one()));
    }

    #[test]
    fn bad_literals_are_refused() {
        for bad in ["", ".", "1.2.3", "1e", "e5", "1x", "1e99", "1/0"] {
            assert!(bad.parse::<Number>().is_err(), "{bad}");
        }
    }
}
