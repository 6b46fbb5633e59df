//! The learned part of vinecs on burn.
