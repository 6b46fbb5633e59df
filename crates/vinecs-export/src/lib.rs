//! Export: glTF 2.0 characters, posed sequences, HTML reports.
