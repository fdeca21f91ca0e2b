//! Sets of episode ids: the finished episodes of a store, the ids a pass over
//! `episodes.jsonl` has seen. One bit an id up to the largest, so that the
//! ids of a million episodes take 125 kB, whatever order they come in.

/// A set of episode ids, one bit an id.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IdSet {
    words: Vec<u64>,
    len: u64,
}

impl IdSet {
    /// The empty set.
    pub fn new() -> IdSet {
        IdSet::default()
    }

    /// Adds `id`; `false` when it was already in.
    pub fn insert(&mut self, id: u64) -> bool {
        let (word, bit) = ((id / 64) as usize, 1u64 << (id % 64));
        if word >= self.words.len() {
            self.words.resize(word + 1, 0);
        }
        let fresh = self.words[word] & bit == 0;
        self.words[word] |= bit;
        self.len += u64::from(fresh);
        fresh
    }

    /// Whether `id` is in.
    pub fn contains(&self, id: u64) -> bool {
        self.words
            .get((id / 64) as usize)
            .is_some_and(|word| word & (1u64 << (id % 64)) != 0)
    }

    /// How many ids are in.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether no id is in.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_each_id_once_in_any_order() {
        let mut set = IdSet::new();
        for id in [130, 0, 63, 64, 130, 7] {
            set.insert(id);
        }
        assert_eq!(set.len(), 5);
        assert!(!set.insert(63) && set.insert(65));
        assert!(set.contains(130) && set.contains(0) && !set.contains(1) && !set.contains(10_000));
    }
}
