//! Shard I of N: how `sweep --shard` and `test --shard` split their work for a batch runner
//! (Slurm's array tasks: docs/cluster.md), and how their merges check that every shard came once.

use serde::{Deserialize, Serialize};

/// Shard I of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let (i, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected I/N, e.g. 0/4"))?;
    let index: usize = i.trim().parse().map_err(|e| format!("`{s}`: I: {e}"))?;
    let count: usize = n.trim().parse().map_err(|e| format!("`{s}`: N: {e}"))?;
    if count == 0 || index >= count {
        return Err(format!("`{s}`: need 0 <= I < N"));
    }
    Ok(Shard { index, count })
}

impl Shard {
    /// Item `i` (of the whole work, in its order) is this shard's: i ≡ I mod N.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index
    }
}

/// The shards given to a merge, checked: all of one N, each index 0..N once. The error names
/// the missing or doubled index.
pub fn check_complete(shards: &[Shard]) -> Result<usize, String> {
    let n = shards.first().map(|s| s.count).ok_or("no shards given")?;
    if let Some(s) = shards.iter().find(|s| s.count != n) {
        return Err(format!("shard {}/{} is of another split than {}/{n}", s.index, s.count, shards[0].index));
    }
    for i in 0..n {
        match shards.iter().filter(|s| s.index == i).count() {
            0 => return Err(format!("shard {i}/{n} is missing")),
            1 => {}
            k => return Err(format!("shard {i}/{n} is given {k} times")),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_or_doubled_shard_is_named() {
        let s = |index| Shard { index, count: 3 };
        assert_eq!(check_complete(&[s(0), s(1), s(2)]), Ok(3));
        assert_eq!(check_complete(&[s(0), s(2)]), Err("shard 1/3 is missing".into()));
        assert_eq!(check_complete(&[s(0), s(1), s(1), s(2)]), Err("shard 1/3 is given 2 times".into()));
        assert!(check_complete(&[s(0), Shard { index: 1, count: 4 }]).unwrap_err().contains("another split"));
    }
}
