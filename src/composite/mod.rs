//! Presence intervals, the contrast and overlap rules of Algorithm 2, and the streaming merge
//! (spec/compositing.md §4–§6).

pub mod presence;
