//! Model-predictive trajectory adaptation (thesis chapter 6).
//!
//! | file | algorithm | block kind |
//! |---|---|---|
//! | [`cog`] | Problem B: CoG trajectory optimisation by conjugate gradient with costates (6.35)–(6.47) | — |

pub mod cog;

pub use cog::{CogOptimizer, CogParams, CogReport};
