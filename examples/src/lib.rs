//! Examples and the `ptr` command-line tool.
