//! The sparse hashed block grid every map stores its voxels in.
//!
//! Space is cut into chunks of 4 × 4 × 4 voxels, hashed by integer chunk key; a chunk holds
//! its 64 cells densely with bit masks of which are known and changed. Memory: one chunk
//! costs `64 × size_of::<T>() + 36` bytes plus about 17 bytes of hash-table entry, so a
//! GP map (24-byte cells: η and Σ(1/σ² − c) as f64, a term count) uses about 1.6 KB per
//! touched chunk — 25 bytes per known voxel when chunks are full — and a log-odds map
//! (8-byte cells: hits and misses) about 565 bytes, more on a scattered surface;
//! [`ChunkGrid::memory_bytes`] reports the real figure.

use rustc_hash::FxHashMap;

use crate::mapping::VoxelKey;

const BITS: i32 = 2;
const SIDE: i32 = 1 << BITS;
const CELLS: usize = (SIDE * SIDE * SIDE) as usize;

/// Key of a chunk: voxel key >> 2 per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct ChunkKey(i32, i32, i32);

impl ChunkKey {
    #[inline]
    fn of(key: VoxelKey) -> (Self, usize) {
        let chunk = ChunkKey(key.x >> BITS, key.y >> BITS, key.z >> BITS);
        let m = SIDE - 1;
        let index = ((key.z & m) << (2 * BITS) | (key.y & m) << BITS | (key.x & m)) as usize;
        (chunk, index)
    }

    fn voxel(self, index: usize) -> VoxelKey {
        let i = index as i32;
        let m = SIDE - 1;
        VoxelKey::new(
            self.0 << BITS | (i & m),
            self.1 << BITS | ((i >> BITS) & m),
            self.2 << BITS | (i >> (2 * BITS)),
        )
    }
}

#[derive(Debug, Clone)]
struct Chunk<T> {
    key: ChunkKey,
    known: u64,
    /// Cells written since `epoch` began.
    changed: u64,
    epoch: u64,
    cells: [T; CELLS],
}

/// Voxel cells of type `T` on a sparse hashed grid of chunks. Chunks live in one arena
/// indexed by a hash table, and writes remember the last chunk they touched (neighbouring
/// writes mostly share it). Writes are tracked per change set (one map insert): the grid
/// lists each cell's first write with what the cell held ([`ChunkGrid::end_change_set`]),
/// so each insert can report exactly which voxels it changed.
#[derive(Debug, Clone)]
pub(crate) struct ChunkGrid<T> {
    chunks: Vec<Chunk<T>>,
    index: FxHashMap<ChunkKey, u32>,
    last: Option<(ChunkKey, u32)>,
    known: usize,
    epoch: u64,
    /// The open change set's first writes: each cell's key and what it held before
    /// (`None`: it was new), in the order of the writes.
    firsts: Vec<(VoxelKey, Option<T>)>,
}

impl<T: Copy + Default> ChunkGrid<T> {
    pub fn new() -> Self {
        Self {
            chunks: Vec::new(),
            index: FxHashMap::default(),
            last: None,
            known: 0,
            epoch: 1,
            firsts: Vec::new(),
        }
    }

    /// Ends the change set: each cell written in it, once, with what it held before it
    /// (`None`: it was new), in the order of their first writes. The next write to any cell
    /// is its first again; the grid holds no memory for change sets between them.
    pub fn end_change_set(&mut self) -> Vec<(VoxelKey, Option<T>)> {
        self.epoch += 1;
        std::mem::take(&mut self.firsts)
    }

    /// The cell of a voxel, if known.
    #[inline]
    pub fn get(&self, key: VoxelKey) -> Option<&T> {
        let (chunk, i) = ChunkKey::of(key);
        let c = &self.chunks[*self.index.get(&chunk)? as usize];
        (c.known >> i & 1 == 1).then(|| &c.cells[i])
    }

    /// The cell of a voxel for writing, set to `init` first if it was unknown; the write
    /// counts as a change of the current change set.
    #[inline]
    pub fn touch(&mut self, key: VoxelKey, init: T) -> &mut T {
        let (chunk, i) = ChunkKey::of(key);
        let slot = match self.last {
            Some((k, slot)) if k == chunk => slot,
            _ => {
                let next = self.chunks.len() as u32;
                let slot = *self.index.entry(chunk).or_insert(next);
                if slot == next {
                    self.chunks.push(Chunk {
                        key: chunk,
                        known: 0,
                        changed: 0,
                        epoch: 0,
                        cells: [T::default(); CELLS],
                    });
                }
                self.last = Some((chunk, slot));
                slot
            }
        };
        let c = &mut self.chunks[slot as usize];
        if c.epoch != self.epoch {
            c.epoch = self.epoch;
            c.changed = 0;
        }
        let known = c.known >> i & 1 == 1;
        if c.changed >> i & 1 == 0 {
            c.changed |= 1 << i;
            self.firsts.push((key, known.then_some(c.cells[i])));
        }
        if !known {
            c.known |= 1 << i;
            c.cells[i] = init;
            self.known += 1;
        }
        &mut c.cells[i]
    }

    /// Sets a cell (restoring a snapshot); end the change set afterwards.
    pub fn set(&mut self, key: VoxelKey, value: T) {
        // Not listed among the change set's first writes: a restore would list every cell.
        let listed = self.firsts.len();
        *self.touch(key, value) = value;
        self.firsts.truncate(listed);
    }

    /// Forgets the cells of `keys` (unknown ones are skipped) and returns what each held,
    /// in `keys`' order, and frees the chunks left with no known cell. Not a change of any
    /// change set: call it between them (after [`Self::end_change_set`]).
    pub fn remove(&mut self, keys: &[VoxelKey]) -> Vec<(VoxelKey, T)> {
        debug_assert!(self.firsts.is_empty(), "no change set is open");
        let mut removed = Vec::new();
        for &key in keys {
            let (chunk, i) = ChunkKey::of(key);
            let Some(&slot) = self.index.get(&chunk) else {
                continue;
            };
            let c = &mut self.chunks[slot as usize];
            if c.known >> i & 1 == 1 {
                c.known &= !(1 << i);
                removed.push((key, std::mem::take(&mut c.cells[i])));
                self.known -= 1;
            }
        }
        // Emptied chunks leave the arena by swap-remove (the last chunk takes the slot),
        // so a removal costs what it removes, not the map's size.
        let mut emptied: Vec<u32> = Vec::new();
        for &(key, _) in &removed {
            let (chunk, _) = ChunkKey::of(key);
            if let Some(&slot) = self.index.get(&chunk)
                && self.chunks[slot as usize].known == 0
            {
                self.index.remove(&chunk);
                emptied.push(slot);
            }
        }
        // Highest slots first, so every slot still to free keeps its place.
        emptied.sort_unstable_by(|a, b| b.cmp(a));
        for slot in emptied {
            self.chunks.swap_remove(slot as usize);
            if let Some(moved) = self.chunks.get(slot as usize) {
                self.index.insert(moved.key, slot);
            }
        }
        if !removed.is_empty() {
            self.last = None;
            // Give memory back once the arena is at most half full (amortised: each
            // shrink follows as many removals as it frees).
            if self.chunks.len() <= self.chunks.capacity() / 2 {
                self.chunks.shrink_to_fit();
                self.index.shrink_to_fit();
            }
        }
        removed
    }

    /// Number of known voxels.
    pub fn len(&self) -> usize {
        self.known
    }

    /// Every known voxel, in storage order.
    pub fn iter_unsorted(&self) -> impl Iterator<Item = (VoxelKey, &T)> + '_ {
        self.chunks.iter().flat_map(|c| {
            (0..CELLS)
                .filter(move |&i| c.known >> i & 1 == 1)
                .map(move |i| (c.key.voxel(i), &c.cells[i]))
        })
    }

    /// Every known voxel, sorted by key.
    pub fn iter_sorted(&self) -> Vec<(VoxelKey, T)> {
        let mut v: Vec<(VoxelKey, T)> = self.iter_unsorted().map(|(k, c)| (k, *c)).collect();
        v.sort_unstable_by_key(|(k, _)| *k);
        v
    }

    /// Bytes held by the chunk arena and the table.
    pub fn memory_bytes(&self) -> usize {
        self.chunks.capacity() * std::mem::size_of::<Chunk<T>>()
            + self.index.capacity() * (std::mem::size_of::<(ChunkKey, u32)>() + 1)
            + self.firsts.capacity() * std::mem::size_of::<(VoxelKey, Option<T>)>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The keys the change set wrote, ending it.
    fn written<T: Copy + Default>(g: &mut ChunkGrid<T>) -> Vec<VoxelKey> {
        g.end_change_set().into_iter().map(|(k, _)| k).collect()
    }

    #[test]
    fn cells_are_found_by_key_including_negative_ones() {
        let mut g: ChunkGrid<f32> = ChunkGrid::new();
        let keys = [
            VoxelKey::new(0, 0, 0),
            VoxelKey::new(-1, -1, -1),
            VoxelKey::new(5, -9, 130),
            VoxelKey::new(3, 3, 3),
        ];
        for (n, k) in keys.iter().enumerate() {
            *g.touch(*k, 0.0) = n as f32 + 1.0;
        }
        assert_eq!(g.len(), 4);
        for (n, k) in keys.iter().enumerate() {
            assert_eq!(g.get(*k), Some(&(n as f32 + 1.0)), "{k:?}");
        }
        assert_eq!(g.get(VoxelKey::new(1, 0, 0)), None);
        let mut sorted: Vec<VoxelKey> = keys.to_vec();
        sorted.sort();
        assert_eq!(
            g.iter_sorted().iter().map(|(k, _)| *k).collect::<Vec<_>>(),
            sorted
        );
        let mut changes = written(&mut g);
        changes.sort();
        assert_eq!(changes, sorted);
        *g.touch(keys[0], 0.0) += 1.0;
        assert_eq!(g.len(), 4);
        assert_eq!(g.get(keys[0]), Some(&2.0), "init applies only to new cells");
        assert_eq!(written(&mut g), vec![keys[0]]);
        assert!(written(&mut g).is_empty());
    }

    /// Removed cells are unknown again, the others keep their values, emptied chunks are
    /// freed, and the grid takes new cells after it.
    #[test]
    fn removed_cells_are_forgotten_and_their_empty_chunks_freed() {
        let mut g: ChunkGrid<f32> = ChunkGrid::new();
        let keys: Vec<VoxelKey> = (0..12).map(|x| VoxelKey::new(4 * x, -4 * x, 8 * x)).collect();
        for (n, k) in keys.iter().enumerate() {
            g.set(*k, n as f32);
        }
        written(&mut g);
        let full = g.memory_bytes();
        let gone = [keys[3], VoxelKey::new(100, 0, 0), keys[7], keys[3]];
        assert_eq!(g.remove(&gone), vec![(keys[3], 3.0), (keys[7], 7.0)]);
        assert_eq!(g.len(), 10);
        assert!(g.memory_bytes() <= full);
        for (n, k) in keys.iter().enumerate() {
            let expected = (n != 3 && n != 7).then_some(n as f32);
            assert_eq!(g.get(*k).copied(), expected, "{k:?}");
        }
        assert!(written(&mut g).is_empty(), "a removal is no change set's");
        *g.touch(keys[3], 0.5) += 1.0;
        assert_eq!((g.get(keys[3]), g.len()), (Some(&1.5), 11));
        assert_eq!(written(&mut g), vec![keys[3]]);
        assert_eq!(g.remove(&keys[..8]).len(), 7);
        assert!(g.memory_bytes() < full, "the arena shrinks once half empty");
        for (n, k) in keys.iter().enumerate().skip(8) {
            assert_eq!(g.get(*k).copied(), Some(n as f32), "{k:?} survives the moves");
        }
        assert_eq!(g.remove(&keys).len(), 4);
        assert_eq!((g.len(), g.iter_unsorted().count()), (0, 0));
    }
}
