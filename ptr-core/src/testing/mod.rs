//! Test support shared by backends: the conformance suite macro and the gradcheck helpers.
