//! Python bindings (see issue: rehab for Python).
