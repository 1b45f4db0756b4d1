//! f64 central finite-difference gradient checks (filled in below).
