//! Why a recording or a replay was refused.

/// Why a recording was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TeachError {
    /// The text is not a recording.
    #[error("not a recording: {reason}")]
    Parse {
        /// What the parser said.
        reason: String,
    },
    /// A version this page does not read.
    #[error("recording version {found} is not supported (this page reads {supported})")]
    Version {
        /// The version in the file.
        found: u32,
        /// The version read here.
        supported: u32,
    },
    /// Fewer than two samples.
    #[error("a recording needs at least two samples, this one has {count}")]
    TooShort {
        /// How many there are.
        count: usize,
    },
    /// A sample with a number that is not finite, times out of order, or the wrong joint count.
    #[error("sample {index} is invalid: {reason}")]
    BadSample {
        /// Which sample.
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A replay speed outside [`crate::SPEED_RANGE`].
    #[error("replay speed {speed} is outside {min}..={max}")]
    Speed {
        /// The speed asked for.
        speed: f64,
        /// Slowest.
        min: f64,
        /// Fastest.
        max: f64,
    },
}
