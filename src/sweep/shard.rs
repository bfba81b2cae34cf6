//! `--shard K/N`: a deterministic 1/N of a sweep's runs (run `i` belongs to shard
//! `i mod N + 1`), so N batch jobs (e.g. a Slurm array) cover the sweep exactly once; the
//! shards' CSVs are joined with `gaitflow sweep merge`.

use anyhow::{Result, bail};

/// Shard `k` of `n` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    /// Parses `K/N` with `1 <= K <= N`.
    pub fn parse(s: &str) -> Result<Shard> {
        let bad = || anyhow::anyhow!("--shard: expected K/N with 1 <= K <= N (e.g. 2/8), found {s:?}");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if !(1..=n).contains(&k) {
            bail!(bad());
        }
        Ok(Shard { k, n })
    }

    /// Whether item `i` (a run index, or a bisection task) belongs to this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.n == self.k - 1
    }
}
