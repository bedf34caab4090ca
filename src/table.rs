//! Numeric tables from CSV text: an optional header line, then rows of finite numbers.

use std::fmt::Write as _;

/// A CSV text that is not a numeric table; line numbers count from 1.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// No data rows.
    #[error("the table has no data rows")]
    Empty,
    /// A field that is not a number.
    #[error("line {line}, column {column}: `{text}` is not a number")]
    NotANumber {
        /// Line number (from 1).
        line: usize,
        /// Column number (from 1).
        column: usize,
        /// The offending field.
        text: String,
    },
    /// A number that is NaN or infinite.
    #[error("line {line}, column {column}: `{text}` is not finite")]
    NotFinite {
        /// Line number (from 1).
        line: usize,
        /// Column number (from 1).
        column: usize,
        /// The offending field.
        text: String,
    },
    /// A row with a different number of fields than the first.
    #[error("line {line} has {got} fields, expected {expected}")]
    Ragged {
        /// Line number (from 1).
        line: usize,
        /// Number of fields of the first row.
        expected: usize,
        /// Number of fields on this line.
        got: usize,
    },
}

/// A dense numeric table, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    header: Option<Vec<String>>,
    cols: usize,
    data: Vec<f64>,
}

impl Table {
    /// Parses CSV text. The first line is a header when any of its fields is not a number;
    /// blank lines are skipped.
    pub fn parse(text: &str) -> Result<Self, TableError> {
        let mut header = None;
        let mut cols = 0;
        let mut data = Vec::new();
        let mut rows = 0;
        for (idx, raw) in text.lines().enumerate() {
            let line = idx + 1;
            let content = raw.trim();
            if content.is_empty() {
                continue;
            }
            let fields: Vec<&str> = content.split(',').map(str::trim).collect();
            if rows == 0 && header.is_none() && fields.iter().any(|f| f.parse::<f64>().is_err()) {
                cols = fields.len();
                header = Some(fields.iter().map(|s| s.to_string()).collect());
                continue;
            }
            if cols == 0 {
                cols = fields.len();
            }
            if fields.len() != cols {
                return Err(TableError::Ragged {
                    line,
                    expected: cols,
                    got: fields.len(),
                });
            }
            for (c, f) in fields.iter().enumerate() {
                let v: f64 = f.parse().map_err(|_| TableError::NotANumber {
                    line,
                    column: c + 1,
                    text: f.to_string(),
                })?;
                if !v.is_finite() {
                    return Err(TableError::NotFinite {
                        line,
                        column: c + 1,
                        text: f.to_string(),
                    });
                }
                data.push(v);
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(TableError::Empty);
        }
        Ok(Self { header, cols, data })
    }

    /// Builds a table from rows of equal length (no header).
    ///
    /// # Panics
    /// If the rows differ in length.
    pub fn from_rows(rows: &[Vec<f64>]) -> Self {
        let cols = rows.first().map_or(0, Vec::len);
        assert!(
            rows.iter().all(|r| r.len() == cols),
            "rows differ in length"
        );
        Self {
            header: None,
            cols,
            data: rows.concat(),
        }
    }

    /// Column names, when the text had a header.
    pub fn header(&self) -> Option<&[String]> {
        self.header.as_deref()
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of data rows.
    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.cols).unwrap_or(0)
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Writes the table as CSV with the given header; numbers in shortest round-trip form.
    pub fn to_csv(&self, header: &[String]) -> String {
        let mut out = header.join(",");
        out.push('\n');
        for i in 0..self.rows() {
            for (c, v) in self.row(i).iter().enumerate() {
                if c > 0 {
                    out.push(',');
                }
                write!(out, "{v}").expect("writing to a String cannot fail");
            }
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_header_and_rows() {
        let t = Table::parse("x,y\n1,2\n\n3.5, -4e-3\n").unwrap();
        assert_eq!(t.header().unwrap(), &["x".to_string(), "y".to_string()]);
        assert_eq!((t.rows(), t.cols()), (2, 2));
        assert_eq!(t.row(1), &[3.5, -4e-3]);
    }

    #[test]
    fn headerless_is_fine() {
        let t = Table::parse("1,2\n3,4").unwrap();
        assert!(t.header().is_none());
        assert_eq!(t.rows(), 2);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            Table::parse("x\n1\n2,3\n").unwrap_err().to_string(),
            "line 3 has 2 fields, expected 1"
        );
        assert_eq!(
            Table::parse("a,b\n1,2\n1,zz\n").unwrap_err().to_string(),
            "line 3, column 2: `zz` is not a number"
        );
        assert!(matches!(
            Table::parse("a\n1\nNaN\n").unwrap_err(),
            TableError::NotFinite { line: 3, .. }
        ));
        assert_eq!(Table::parse("a,b\n").unwrap_err(), TableError::Empty);
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let t = Table::from_rows(&[vec![0.1 + 0.2, 1e-300], vec![-3.0, 7.25]]);
        let back = Table::parse(&t.to_csv(&["a".into(), "b".into()])).unwrap();
        assert_eq!(back.row(0), t.row(0));
        assert_eq!(back.row(1), t.row(1));
    }
}
