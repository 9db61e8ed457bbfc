//! Helpers for egodrive's cross-crate integration tests (the tests live in `tests/tests/`).
#![warn(missing_docs)]
