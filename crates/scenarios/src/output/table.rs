//! The solution as columns of numbers: `solution.csv` parsed from its file, or filled by the
//! writer when the run keeps its solution in memory ([`crate::run::run_in_memory`]). Each value
//! is the file's text read by `str::parse::<f64>` (correctly rounded), or, in memory, the same
//! number computed without the text ([`crate::output::format::fixed_value`]), so the columns
//! equal the file to the last digit whichever way they were made.
//!
//! ```
//! use scenarios::output::SolutionTable;
//! let mut t = SolutionTable::default();
//! t.push_csv("solution.csv", "t_s,static\n1.5,1\n2.5,\n").unwrap();
//! assert_eq!(t.names, ["t_s", "static"]);
//! assert_eq!(t.values[0], [1.5, 2.5]);
//! assert!(t.values[1][1].is_nan()); // an empty cell
//! ```

/// Named `f64` columns of one length (an empty CSV cell is NaN).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolutionTable {
    /// Column names, from the header.
    pub names: Vec<String>,
    /// One vector per column.
    pub values: Vec<Vec<f64>>,
    /// Lines read so far (the header included), for the line numbers of messages.
    lines: usize,
}

impl SolutionTable {
    /// An empty table of the columns `names`.
    ///
    /// ```
    /// use scenarios::output::SolutionTable;
    /// let t = SolutionTable::new(vec!["t_s".into(), "h_m".into()]);
    /// assert_eq!((t.values.len(), t.rows()), (2, 0));
    /// ```
    pub fn new(names: Vec<String>) -> Self {
        let values = names.iter().map(|_| Vec::new()).collect();
        Self { names, values, lines: 1 }
    }

    /// The table of the whole CSV text `text` of `file` (named in messages).
    pub fn from_csv(file: &str, text: &str) -> Result<Self, String> {
        let mut t = Self::default();
        t.push_csv(file, text)?;
        if t.lines == 0 {
            return Err(format!("{file}: empty file (no header)"));
        }
        Ok(t)
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.values.first().map_or(0, Vec::len)
    }

    /// Appends whole lines of CSV text (the first line ever pushed is the header). A cell that
    /// is not a number, or a missing one, is an error naming `file`, the line and the column.
    pub fn push_csv(&mut self, file: &str, text: &str) -> Result<(), String> {
        for line in text.lines() {
            self.lines += 1;
            if self.lines == 1 {
                self.names = line.split(',').map(|s| s.trim().to_string()).collect();
                self.values = self.names.iter().map(|_| Vec::new()).collect();
                continue;
            }
            if line.trim().is_empty() {
                continue;
            }
            let mut cells = line.split(',');
            for (k, col) in self.values.iter_mut().enumerate() {
                let name = &self.names[k];
                let cell = cells.next().ok_or_else(|| {
                    format!(
                        "{file}:{}: {name}: missing value ({} columns in the header)",
                        self.lines,
                        self.names.len()
                    )
                })?;
                let cell = cell.trim();
                col.push(if cell.is_empty() {
                    f64::NAN
                } else {
                    cell.parse::<f64>()
                        .map_err(|_| format!("{file}:{}: {name}: {cell:?} is not a number", self.lines))?
                });
            }
        }
        Ok(())
    }
}
