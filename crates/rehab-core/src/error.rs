//! Typed errors. Every error that comes from bad input names the field, the value and the
//! accepted range, so that the CLI and the Python bindings can print it as it is.

/// The crate-wide error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RehabError {
    /// A scalar parameter outside its accepted range (or not finite).
    #[error("`{field}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        /// Name of the offending field, e.g. `tau_s`.
        field: &'static str,
        /// The value that was given.
        value: f64,
        /// The accepted range in words, e.g. `a finite value > 0`.
        expected: &'static str,
    },
    /// A gain below the bound a theorem needs of it (Sharifi et al. eq. (22)).
    #[error(
        "`{field}`[{joint}] = {value} is below its bound {bound_name} = {bound} (Sharifi et al. \
         eq. (22)); set `accept_gains_below_bounds` to run it anyway"
    )]
    BelowBound {
        /// The gain, e.g. `k3`.
        field: &'static str,
        /// Its joint (0-based).
        joint: usize,
        /// The value given.
        value: f64,
        /// The bound's name, e.g. `k_G + k_d`.
        bound_name: &'static str,
        /// The bound's value.
        bound: f64,
    },
    /// Matrices or vectors whose sizes do not fit together.
    #[error("`{field}` has size {got_rows}×{got_cols}, expected {expected_rows}×{expected_cols}")]
    SizeMismatch {
        /// Name of the offending matrix.
        field: &'static str,
        /// Rows given.
        got_rows: usize,
        /// Columns given.
        got_cols: usize,
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
    },
    /// A grid or range that is empty or reversed.
    #[error("grid `{field}` is invalid: {reason}")]
    BadGrid {
        /// Name of the axis.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A configuration at a singularity of a representation or a mechanism.
    #[error("singular configuration: {what} (measure {measure})")]
    Singular {
        /// Which singularity.
        what: &'static str,
        /// The value of its measure there.
        measure: f64,
    },
    /// A target the mechanism cannot reach.
    #[error("unreachable: {what}")]
    Unreachable {
        /// What could not be reached.
        what: &'static str,
    },
    /// A numerical routine did not converge or met a singular matrix.
    #[error("numerical failure in {what}")]
    Numerical {
        /// What failed.
        what: &'static str,
    },
}

impl RehabError {
    /// `OutOfRange` for `field` with `value`.
    #[must_use]
    pub const fn out_of_range(field: &'static str, value: f64, expected: &'static str) -> Self {
        Self::OutOfRange {
            field,
            value,
            expected,
        }
    }
}

/// Check that `value` is finite and strictly positive.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `field`.
pub fn positive(field: &'static str, value: f64) -> Result<f64, RehabError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RehabError::out_of_range(field, value, "a finite value > 0"))
    }
}

/// Check that `value` is finite and not negative.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `field`.
pub fn non_negative(field: &'static str, value: f64) -> Result<f64, RehabError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(RehabError::out_of_range(
            field,
            value,
            "a finite value >= 0",
        ))
    }
}

/// Check that `value` is finite.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `field`.
pub fn finite(field: &'static str, value: f64) -> Result<f64, RehabError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(RehabError::out_of_range(field, value, "a finite value"))
    }
}
