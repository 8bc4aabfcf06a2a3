//! A set of voxels as bits, one a voxel in 8 × 8 × 8 blocks: membership in one hash
//! lookup, a block's members without visiting its empty neighbours, and a block's x rows
//! as bytes, so that a run of voxels along x is counted with a mask and a popcount.
//! Memory: 64 bytes a block and its table entry; a block whose last member leaves is
//! dropped.

use rustc_hash::FxHashMap;

use crate::mapping::VoxelKey;

/// Block edge, voxels.
pub(crate) const BLOCK: i32 = 8;

/// A block's bits: voxel (x, y, z) of the block is bit `x + 8 y` of word `z`, i.e. bit
/// `x + 8 y + 64 z` of the whole: the row at (y, z) is byte `y` of word `z`.
pub(crate) type BlockBits = [u64; 8];

/// The block holding `k`, and `k`'s bit in it (`x + 8 y + 64 z`).
pub(crate) fn block_of(k: VoxelKey) -> (VoxelKey, usize) {
    let b = VoxelKey::new(
        k.x.div_euclid(BLOCK),
        k.y.div_euclid(BLOCK),
        k.z.div_euclid(BLOCK),
    );
    let i = k.x.rem_euclid(BLOCK) + BLOCK * (k.y.rem_euclid(BLOCK) + BLOCK * k.z.rem_euclid(BLOCK));
    (b, i as usize)
}

/// The voxel of bit `i` of block `b`.
pub(crate) fn voxel_of(b: VoxelKey, i: usize) -> VoxelKey {
    let i = i as i32;
    VoxelKey::new(
        b.x * BLOCK + i % BLOCK,
        b.y * BLOCK + (i / BLOCK) % BLOCK,
        b.z * BLOCK + i / (BLOCK * BLOCK),
    )
}

/// A set of voxel keys.
#[derive(Debug, Clone, Default)]
pub(crate) struct VoxelSet {
    index: FxHashMap<VoxelKey, u32>,
    /// Each block's key and bits, in one arena.
    keys: Vec<VoxelKey>,
    bits: Vec<BlockBits>,
    len: usize,
}

impl VoxelSet {
    /// Members.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Blocks with a member.
    pub fn block_count(&self) -> usize {
        self.keys.len()
    }

    /// Whether `k` is a member.
    pub fn contains(&self, k: VoxelKey) -> bool {
        let (b, i) = block_of(k);
        self.block(b)
            .is_some_and(|bits| bits[i / 64] >> (i % 64) & 1 == 1)
    }

    /// Adds `k`; false if it was a member already.
    pub fn insert(&mut self, k: VoxelKey) -> bool {
        let (b, i) = block_of(k);
        let slot = *self.index.entry(b).or_insert_with(|| {
            self.keys.push(b);
            self.bits.push([0; 8]);
            (self.keys.len() - 1) as u32
        });
        let word = &mut self.bits[slot as usize][i / 64];
        let bit = 1u64 << (i % 64);
        let new = *word & bit == 0;
        *word |= bit;
        self.len += usize::from(new);
        new
    }

    /// Removes `k`; false if it was not a member.
    pub fn remove(&mut self, k: VoxelKey) -> bool {
        let (b, i) = block_of(k);
        let Some(&slot) = self.index.get(&b) else {
            return false;
        };
        let bits = &mut self.bits[slot as usize];
        let bit = 1u64 << (i % 64);
        if bits[i / 64] & bit == 0 {
            return false;
        }
        bits[i / 64] &= !bit;
        self.len -= 1;
        if bits.iter().all(|w| *w == 0) {
            self.index.remove(&b);
            self.keys.swap_remove(slot as usize);
            self.bits.swap_remove(slot as usize);
            if let Some(moved) = self.keys.get(slot as usize) {
                self.index.insert(*moved, slot);
            }
        }
        true
    }

    /// The bits of block `b`, if it has a member.
    pub fn block(&self, b: VoxelKey) -> Option<&BlockBits> {
        self.index.get(&b).map(|&slot| &self.bits[slot as usize])
    }

    /// The keys of the blocks with a member.
    pub fn blocks(&self) -> impl Iterator<Item = VoxelKey> + '_ {
        self.keys.iter().copied()
    }

    /// The members of block `b`.
    pub fn in_block(&self, b: VoxelKey) -> impl Iterator<Item = VoxelKey> + '_ {
        self.block(b).into_iter().flat_map(move |bits| members(b, bits))
    }

    /// Every member, block by block.
    pub fn iter(&self) -> impl Iterator<Item = VoxelKey> + '_ {
        self.keys
            .iter()
            .zip(&self.bits)
            .flat_map(|(&b, bits)| members(b, bits))
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.keys.capacity() * std::mem::size_of::<VoxelKey>()
            + self.bits.capacity() * std::mem::size_of::<BlockBits>()
            + self.index.capacity() * (std::mem::size_of::<(VoxelKey, u32)>() + 1)
    }
}

/// The voxels of the set bits of block `b`.
fn members(b: VoxelKey, bits: &BlockBits) -> impl Iterator<Item = VoxelKey> + '_ {
    bits.iter().enumerate().flat_map(move |(z, &word)| {
        let mut rest = word;
        std::iter::from_fn(move || {
            (rest != 0).then(|| {
                let bit = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                voxel_of(b, 64 * z + bit)
            })
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;
    use std::collections::BTreeSet;

    #[test]
    fn it_holds_what_a_set_of_keys_holds() {
        let mut rng = SeededRng::new(7);
        let mut set = VoxelSet::default();
        let mut truth = BTreeSet::new();
        for _ in 0..20_000 {
            let mut c = || (rng.uniform() * 40.0).floor() as i32 - 20;
            let k = VoxelKey::new(c(), c(), c());
            if rng.uniform() < 0.6 {
                assert_eq!(set.insert(k), truth.insert(k));
            } else {
                assert_eq!(set.remove(k), truth.remove(&k));
            }
            assert_eq!(set.len(), truth.len());
        }
        let members: BTreeSet<VoxelKey> = set.iter().collect();
        assert_eq!(members, truth);
        for z in -21..21 {
            for y in -21..21 {
                for x in -21..21 {
                    let k = VoxelKey::new(x, y, z);
                    assert_eq!(set.contains(k), truth.contains(&k), "{k:?}");
                }
            }
        }
        // Emptied blocks are dropped, and each block lists its own members.
        let blocks: BTreeSet<VoxelKey> = truth.iter().map(|k| block_of(*k).0).collect();
        assert_eq!(set.blocks().collect::<BTreeSet<_>>(), blocks);
        for b in blocks {
            let listed: BTreeSet<VoxelKey> = set.in_block(b).collect();
            let expected: BTreeSet<VoxelKey> =
                truth.iter().copied().filter(|k| block_of(*k).0 == b).collect();
            assert_eq!(listed, expected);
        }
        for k in truth {
            set.remove(k);
        }
        assert_eq!((set.len(), set.block_count()), (0, 0));
    }

    #[test]
    fn bits_and_voxels_correspond() {
        for k in [
            VoxelKey::new(0, 0, 0),
            VoxelKey::new(-1, 7, -9),
            VoxelKey::new(13, -8, 8),
        ] {
            let (b, i) = block_of(k);
            assert_eq!(voxel_of(b, i), k);
            // Bit x + 8 y + 64 z: the row (y, z) is byte y of word z.
            let (x, y, z) = (k.x.rem_euclid(8), k.y.rem_euclid(8), k.z.rem_euclid(8));
            assert_eq!(i, (x + 8 * y + 64 * z) as usize);
        }
    }
}
