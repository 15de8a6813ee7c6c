//! A fuzz harness for lumetric on stable Rust.
//!
//! `lumetric-fuzz --target NAME|all --seconds S` loads each target's seed
//! corpus (`fuzz/corpus/<target>/`, plus `fuzz/regressions/<target>/`),
//! mutates it ([`mutate`]), and runs every mutant through the target's reader
//! ([`targets`]) in a child process ([`harness`]): a panic is caught, an abort
//! (stack overflow, failed allocation under the memory limit) or a hang ends
//! the child and the parent saves the input it was running. Findings go to
//! `fuzz/crashes/<target>/` with a note and a one-line repro; the run exits 1
//! when there is any. `--replay FILE|DIR...` runs given inputs once each.
#![deny(missing_docs)]

pub mod corpus;
pub mod harness;
pub mod mutate;
pub mod rng;
pub mod targets;
