//! The NFF token stream: whitespace-separated tokens with their line and
//! column, `#` comments dropped. Owns positions; must not interpret tokens.

/// One token and where it starts (1-based line and column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Token<'a> {
    /// The token's text.
    pub text: &'a str,
    /// 1-based line.
    pub line: u32,
    /// 1-based column.
    pub column: u32,
}

/// Splits NFF text into tokens.
pub struct Lexer<'a> {
    text: &'a str,
    pos: usize,
    line: u32,
    column: u32,
    peeked: Option<Option<Token<'a>>>,
}

impl<'a> Lexer<'a> {
    /// A lexer over `text`.
    pub fn new(text: &'a str) -> Self {
        Lexer {
            text,
            pos: 0,
            line: 1,
            column: 1,
            peeked: None,
        }
    }

    /// Position just past the last character (for "unexpected end of file").
    pub fn end_position(&self) -> (u32, u32) {
        let mut line = 1;
        let mut column = 1;
        for c in self.text.chars() {
            if c == '\n' {
                line += 1;
                column = 1;
            } else {
                column += 1;
            }
        }
        (line, column)
    }

    /// The next token without consuming it.
    pub fn peek(&mut self) -> Option<Token<'a>> {
        if self.peeked.is_none() {
            self.peeked = Some(self.scan());
        }
        self.peeked.unwrap()
    }

    /// The next token.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Token<'a>> {
        match self.peeked.take() {
            Some(t) => t,
            None => self.scan(),
        }
    }

    fn bump(&mut self, c: char) {
        self.pos += c.len_utf8();
        if c == '\n' {
            self.line += 1;
            self.column = 1;
        } else {
            self.column += 1;
        }
    }

    fn scan(&mut self) -> Option<Token<'a>> {
        loop {
            let c = self.text[self.pos..].chars().next()?;
            if c.is_whitespace() {
                self.bump(c);
            } else if c == '#' {
                while let Some(c) = self.text[self.pos..].chars().next() {
                    if c == '\n' {
                        break;
                    }
                    self.bump(c);
                }
            } else {
                break;
            }
        }
        let (start, line, column) = (self.pos, self.line, self.column);
        while let Some(c) = self.text[self.pos..].chars().next() {
            if c.is_whitespace() || c == '#' {
                break;
            }
            self.bump(c);
        }
        Some(Token {
            text: &self.text[start..self.pos],
            line,
            column,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_carry_line_and_column_and_skip_comments() {
        let mut l = Lexer::new("s 1 2 # comment\n  3\t4\n");
        let all: Vec<_> = std::iter::from_fn(|| l.next()).collect();
        let texts: Vec<_> = all.iter().map(|t| t.text).collect();
        assert_eq!(texts, ["s", "1", "2", "3", "4"]);
        assert_eq!((all[3].line, all[3].column), (2, 3));
        assert_eq!((all[4].line, all[4].column), (2, 5));
    }
}
