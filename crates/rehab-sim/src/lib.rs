//! rehab-sim library.
