use super::language::{Expr, FUNCTIONS, Math};
use super::number::Number;
use egg::{Id, RecExpr, Symbol};
use std::fmt;

/// Nesting deeper than this is refused (it bounds every recursive walk of a parsed expression).
pub const MAX_DEPTH: usize = 200;

/// Expressions longer than this many characters are refused before they are parsed: a model's
/// expressions are tens of characters, and the bound keeps every later stage's memory (about
/// 60 bytes a character) and time proportionate to a real model.
pub const MAX_LEN: usize = 10_000;

/// A syntax error in an expression: the 1-based column (in characters) and what was expected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError {
    /// 1-based character column inside the expression text.
    pub column: usize,
    /// What is wrong, lower case.
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "column {}: {}", self.column, self.message)
    }
}

impl std::error::Error for ParseError {}

impl Expr {
    /// Parses infix text.
    ///
    /// Precedence, loosest first: `+ -` (left), `* /` (left), unary `-`, `^` (right; `-x^2` is
    /// `-(x^2)`, `2^-1` is allowed), postfix `'` (time derivative), then numbers, identifiers,
    /// `f(x)` for f in sin cos tan exp log sqrt, and parentheses.
    ///
    /// ```
    /// use gearforge_core::expr::Expr;
    /// assert_eq!(Expr::parse("a - b - c").unwrap().sexp(), "(- (- a b) c)");
    /// assert_eq!(Expr::parse("a^b^c").unwrap().sexp(), "(^ a (^ b c))");
    /// let err = Expr::parse("2 * (x + ").unwrap_err();
    /// assert_eq!(err.column, 10);
    /// ```
    pub fn parse(text: &str) -> Result<Expr, ParseError> {
        if text.chars().nth(MAX_LEN).is_some() {
            return Err(ParseError {
                column: MAX_LEN + 1,
                message: format!("the expression is longer than {MAX_LEN} characters"),
            });
        }
        let chars: Vec<char> = text.chars().collect();
        let mut p = Parser {
            chars: &chars,
            pos: 0,
            rec: RecExpr::default(),
            depth: 0,
        };
        p.skip_ws();
        if p.pos == chars.len() {
            return Err(p.error("expected an expression, found nothing"));
        }
        p.sum()?;
        p.skip_ws();
        if p.pos < chars.len() {
            let c = chars[p.pos];
            let msg = if c == ')' {
                "unmatched `)`".to_owned()
            } else {
                format!("expected an operator or the end, found `{c}`")
            };
            return Err(p.error(&msg));
        }
        Ok(Expr::from_rec(p.rec).expect("a parsed expression has a node"))
    }
}

struct Parser<'a> {
    chars: &'a [char],
    pos: usize,
    rec: RecExpr<Math>,
    depth: usize,
}

impl Parser<'_> {
    fn error(&self, message: &str) -> ParseError {
        ParseError {
            column: self.pos + 1,
            message: message.to_owned(),
        }
    }

    fn peek(&self) -> Option<char> {
        self.chars.get(self.pos).copied()
    }

    fn skip_ws(&mut self) {
        while self.peek().is_some_and(char::is_whitespace) {
            self.pos += 1;
        }
    }

    fn enter(&mut self) -> Result<(), ParseError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(self.error(&format!("expression nested deeper than {MAX_DEPTH} levels")));
        }
        Ok(())
    }

    fn sum(&mut self) -> Result<Id, ParseError> {
        self.enter()?;
        let mut lhs = self.product()?;
        loop {
            self.skip_ws();
            let op = match self.peek() {
                Some('+') => Math::Add as fn([Id; 2]) -> Math,
                Some('-') => Math::Sub,
                _ => break,
            };
            self.pos += 1;
            let rhs = self.product()?;
            lhs = self.rec.add(op([lhs, rhs]));
        }
        self.depth -= 1;
        Ok(lhs)
    }

    fn product(&mut self) -> Result<Id, ParseError> {
        let mut lhs = self.unary()?;
        loop {
            self.skip_ws();
            let op = match self.peek() {
                Some('*') => Math::Mul as fn([Id; 2]) -> Math,
                Some('/') => Math::Div,
                _ => break,
            };
            self.pos += 1;
            let rhs = self.unary()?;
            lhs = self.rec.add(op([lhs, rhs]));
        }
        Ok(lhs)
    }

    fn unary(&mut self) -> Result<Id, ParseError> {
        self.skip_ws();
        if self.peek() == Some('-') {
            self.pos += 1;
            self.enter()?;
            let inner = self.unary()?;
            self.depth -= 1;
            return Ok(self.rec.add(Math::Neg([inner])));
        }
        if self.peek() == Some('+') {
            return Err(self.error("unary `+` is not allowed; remove it"));
        }
        self.power()
    }

    fn power(&mut self) -> Result<Id, ParseError> {
        let base = self.postfix()?;
        self.skip_ws();
        if self.peek() == Some('^') {
            self.pos += 1;
            self.enter()?;
            let exp = self.unary()?;
            self.depth -= 1;
            return Ok(self.rec.add(Math::Pow([base, exp])));
        }
        Ok(base)
    }

    fn postfix(&mut self) -> Result<Id, ParseError> {
        let mut e = self.primary()?;
        while self.peek() == Some('\'') {
            self.pos += 1;
            e = self.rec.add(Math::Dt([e]));
        }
        Ok(e)
    }

    fn primary(&mut self) -> Result<Id, ParseError> {
        self.skip_ws();
        let Some(c) = self.peek() else {
            return Err(self.error("expected a number, a name or `(`, found the end"));
        };
        if c.is_ascii_digit() || c == '.' {
            return self.number();
        }
        if c.is_ascii_alphabetic() || c == '_' {
            let start = self.pos;
            while self
                .peek()
                .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                self.pos += 1;
            }
            let name: String = self.chars[start..self.pos].iter().collect();
            let after_name = self.pos;
            self.skip_ws();
            if self.peek() == Some('(') {
                let open = self.pos;
                self.pos += 1;
                let arg = self.sum()?;
                self.expect_close(open)?;
                return match Math::function(&name, arg) {
                    Some(node) => Ok(self.rec.add(node)),
                    None => Err(ParseError {
                        column: start + 1,
                        message: format!(
                            "unknown function `{name}`; expected one of {}",
                            FUNCTIONS.join(", ")
                        ),
                    }),
                };
            }
            self.pos = after_name;
            if FUNCTIONS.contains(&name.as_str()) {
                return Err(ParseError {
                    column: start + 1,
                    message: format!("function `{name}` needs an argument in parentheses"),
                });
            }
            return Ok(self.rec.add(Math::Symbol(Symbol::from(name.as_str()))));
        }
        if c == '(' {
            let open = self.pos;
            self.pos += 1;
            let e = self.sum()?;
            self.expect_close(open)?;
            return Ok(e);
        }
        let msg = match c {
            ')' => "expected an expression before `)`".to_owned(),
            '*' | '/' | '^' | '\'' => format!("expected an operand before `{c}`"),
            _ => format!("unexpected character `{c}`"),
        };
        Err(self.error(&msg))
    }

    fn expect_close(&mut self, open: usize) -> Result<(), ParseError> {
        self.skip_ws();
        match self.peek() {
            Some(')') => {
                self.pos += 1;
                Ok(())
            }
            Some(c) => Err(self.error(&format!("expected `)` or an operator, found `{c}`"))),
            None => Err(ParseError {
                column: self.pos + 1,
                message: format!("unclosed `(` opened at column {}", open + 1),
            }),
        }
    }

    fn number(&mut self) -> Result<Id, ParseError> {
        let start = self.pos;
        while self.peek().is_some_and(|c| c.is_ascii_digit() || c == '.') {
            self.pos += 1;
        }
        if matches!(self.peek(), Some('e' | 'E')) {
            let save = self.pos;
            self.pos += 1;
            if matches!(self.peek(), Some('+' | '-')) {
                self.pos += 1;
            }
            if self.peek().is_some_and(|c| c.is_ascii_digit()) {
                while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                    self.pos += 1;
                }
            } else {
                self.pos = save;
            }
        }
        let text: String = self.chars[start..self.pos].iter().collect();
        let n: Number = text
            .parse()
            .map_err(|e: super::number::NumberError| ParseError {
                column: start + 1,
                message: e.0,
            })?;
        if self
            .peek()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        {
            return Err(self.error(&format!(
                "a name cannot follow the number `{text}` directly; write `{text}*...`"
            )));
        }
        Ok(self.rec.add(Math::Num(n)))
    }
}
