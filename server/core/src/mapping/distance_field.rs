//! A Euclidean distance field on the voxel grid: for every voxel within `max_distance` of
//! an obstacle, its nearest obstacle voxel (centre to centre), kept exact as obstacles
//! come and go.
//!
//! Exactness is what the usual wavefront (voxblox, FIESTA) gives up: a wave that carries
//! one site per voxel misses the grid points of a Voronoi cell that are not connected
//! to the site through points of the same cell. Here each new obstacle `s` runs its own
//! wave, which takes a voxel where `s` is nearer than its obstacle, and enters every face
//! neighbour `q` within √3/2 of the half-space of points at least as near `s` as `q`'s
//! own obstacle `t` — a test every voxel within √3/2 of `s`'s cell passes, as that cell
//! lies in the half-space. The voxels whose cubes the segment from `s` to a voxel `p` of
//! its (convex) cell crosses are face-connected and each centre is within √3/2 of the
//! segment, so the wave walks them to `p`: no voxel of the cell is missed, and the wave
//! goes no further than the cell and a band √3/2 wide around it. A wave that grows past
//! a few thousand voxels (an obstacle far from the others, whose cell may be the whole
//! ball of the reach) goes on block by block, scanning each 8³ block it enters and
//! entering the neighbours of a block one of whose voxels passes the same test: the
//! blocks whose cubes meet the cell are face-connected and each has such a voxel.
//! A removed obstacle's voxels are found the same way (its old cell), reset, and each is
//! given its nearest obstacle by a search among the obstacles near the removed one,
//! pruned by the triangle inequality, which is exact by construction.
//!
//! Storage: per 8³ block, each voxel's offset to its nearest obstacle as three `i8` (so
//! `max_distance` is at most 126 voxels): 3 bytes a voxel, distances recomputed exactly
//! from integer offsets.

use std::collections::VecDeque;

use rustc_hash::{FxHashMap, FxHashSet};

use crate::error::FieldError;
use crate::mapping::VoxelKey;
use crate::mapping::voxel_set::{BLOCK, VoxelSet, block_of, voxel_of};

const WHAT: &str = "distance field";

const BLOCK_VOXELS: usize = (BLOCK * BLOCK * BLOCK) as usize;
/// The longest reach, voxels, that an `i8` offset holds with room to spare.
pub const MAX_REACH_VOXELS: i32 = 126;
/// No obstacle within reach.
const NONE: [i8; 3] = [i8::MIN; 3];
/// How far the centres of the voxels a segment crosses are from it, voxels: √3/2 and a
/// margin for rounding.
const LINE_SLACK: f64 = 0.866_026;
/// An orphan whose face neighbour's obstacle is within this many voxels² searches the
/// blocks around it rather than the removed obstacle's candidates.
const NEAR_SEARCH_SQ: i32 = 16 * 16;

type Block = Box<[[i8; 3]; BLOCK_VOXELS]>;

/// Blocks a [`Cursor`] remembers: those of a 4 × 4 × 4 neighbourhood, one each.
const CURSOR_ENTRIES: usize = 64;
/// A remembered block that the field does not hold.
const ABSENT: u32 = u32::MAX;

/// The blocks last looked up and their places in the field's arena, so that a wave's
/// neighbours (mostly in blocks it has just been in) need no hash lookup. A block found
/// absent is trusted only while the field has made no block since.
#[derive(Debug)]
struct Cursor {
    /// Block, its place (or [`ABSENT`]), and the field's block count then.
    entries: [(VoxelKey, u32, u32); CURSOR_ENTRIES],
}

impl Default for Cursor {
    fn default() -> Self {
        Self {
            entries: [(VoxelKey::new(i32::MIN, i32::MIN, i32::MIN), ABSENT, u32::MAX); CURSOR_ENTRIES],
        }
    }
}

impl Cursor {
    fn entry(&mut self, block: VoxelKey) -> &mut (VoxelKey, u32, u32) {
        let i = (block.x & 3) | (block.y & 3) << 2 | (block.z & 3) << 4;
        &mut self.entries[i as usize]
    }
}

/// Voxels a wave visits one by one before it goes block by block instead.
const VOXEL_WAVE_LIMIT: usize = 4096;

/// Whether a voxel `to_site` voxels² from `site`, whose nearest obstacle is `nearest`, is
/// within [`LINE_SLACK`] of the half-space of points at least as near `site` as that
/// obstacle (any voxel without one).
fn spreads(site: VoxelKey, to_site: i32, nearest: Option<Nearest>) -> bool {
    match nearest {
        None => true,
        Some(n) if n.obstacle == site => true,
        // The signed distance to the bisector, (|q − s|² − |q − t|²) / 2|t − s|, within the
        // slack: squared, so as to need no root.
        Some(n) => {
            let excess = f64::from(to_site - n.squared_voxels);
            excess <= 0.0
                || excess * excess <= 4.0 * LINE_SLACK * LINE_SLACK * f64::from(squared(site, n.obstacle))
        }
    }
}

/// A voxel a wave visits.
#[derive(Debug, Clone, Copy)]
struct WaveVoxel {
    key: VoxelKey,
    /// Whether the field keeps its distance (it is in the domain).
    kept: bool,
    /// Squared distance to the wave's site, voxels².
    to_site: i32,
    /// Its nearest obstacle, before the visit.
    nearest: Option<Nearest>,
}

/// Two voxels of blocks `b` apart along an axis are at least this many voxels apart.
fn block_gap(b: i32) -> i32 {
    if b == 0 { 0 } else { (b.abs() - 1) * BLOCK + 1 }
}

pub(crate) fn squared(a: VoxelKey, b: VoxelKey) -> i32 {
    let (dx, dy, dz) = (a.x - b.x, a.y - b.y, a.z - b.z);
    dx * dx + dy * dy + dz * dz
}

/// The nearest obstacle of a voxel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// The obstacle voxel.
    pub obstacle: VoxelKey,
    /// Squared distance between the centres, in voxels².
    pub squared_voxels: i32,
}

/// An exact, incrementally kept distance field to a set of obstacle voxels.
#[derive(Debug, Clone)]
pub struct DistanceField {
    reach: i32,
    reach_sq: i32,
    /// The obstacles, by block for the searches that refill a removed obstacle's voxels.
    obstacles: VoxelSet,
    /// Each block's place in `blocks`.
    index: FxHashMap<VoxelKey, u32>,
    blocks: Vec<Block>,
    /// Where distances are kept (`None`: everywhere within reach).
    domain: Option<VoxelSet>,
    /// Block offsets by their least squared distance, voxels², for the search that
    /// gives a voxel entering the domain its nearest obstacle.
    search_order: Vec<(VoxelKey, i32)>,
    /// A wave's seen voxels, one bit each in the cube of the reach around its site, kept
    /// between waves (clearing the words a wave touched costs less than a new one).
    seen: SeenBits,
    /// The voxels whose nearest obstacle changed, while asked for.
    changes: Option<Vec<VoxelKey>>,
}

/// Bits, and the words set since they were last cleared.
#[derive(Debug, Clone, Default)]
struct SeenBits {
    words: Vec<u64>,
    touched: Vec<u32>,
}

impl SeenBits {
    /// Sets bit `i`; false if it was set already.
    fn mark(&mut self, i: usize) -> bool {
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        let w = &mut self.words[word];
        if *w & bit != 0 {
            return false;
        }
        if *w == 0 {
            self.touched.push(word as u32);
        }
        *w |= bit;
        true
    }

    /// Clears every bit set, touching only their words.
    fn clear(&mut self) {
        for word in self.touched.drain(..) {
            self.words[word as usize] = 0;
        }
    }
}

impl DistanceField {
    /// An empty field that holds distances up to `reach` voxels.
    pub fn new(reach: i32) -> Result<Self, FieldError> {
        if !(1..=MAX_REACH_VOXELS).contains(&reach) {
            return Err(FieldError::new(
                WHAT,
                "max_distance",
                format_args!("must be 1 to {MAX_REACH_VOXELS} voxels, not {reach}"),
            ));
        }
        let blocks = reach / BLOCK + 2;
        let mut search_order = Vec::new();
        for z in -blocks..=blocks {
            for y in -blocks..=blocks {
                for x in -blocks..=blocks {
                    let least = block_gap(x).pow(2) + block_gap(y).pow(2) + block_gap(z).pow(2);
                    if least <= reach * reach {
                        search_order.push((VoxelKey::new(x, y, z), least));
                    }
                }
            }
        }
        search_order.sort_by_key(|&(b, least)| (least, b));
        Ok(Self {
            reach,
            reach_sq: reach * reach,
            obstacles: VoxelSet::default(),
            index: FxHashMap::default(),
            blocks: Vec::new(),
            domain: None,
            search_order,
            seen: SeenBits::default(),
            changes: None,
        })
    }

    /// An empty field that keeps distances only at the voxels of a domain (none yet),
    /// which [`Self::update_within`] changes. For each domain voxel `p` and its nearest
    /// obstacle `s`, the voxels the segment from `s` to `p` crosses must lie in the domain
    /// or within √3 voxels of `s` — as they do for free space and the non-free voxels
    /// bordering it, the nearest of which to a free voxel no other non-free voxel nearer
    /// can hide (a voxel the segment crosses more than √3 from `s` is nearer `p` than `s`).
    pub fn within_domain(reach: i32) -> Result<Self, FieldError> {
        Ok(Self {
            domain: Some(VoxelSet::default()),
            ..Self::new(reach)?
        })
    }

    /// How far it holds distances, voxels.
    pub fn reach(&self) -> i32 {
        self.reach
    }

    /// Whether `key` is an obstacle.
    pub fn is_obstacle(&self, key: VoxelKey) -> bool {
        self.obstacles.contains(key)
    }

    /// The obstacles.
    pub(crate) fn obstacles(&self) -> &VoxelSet {
        &self.obstacles
    }

    /// How many obstacles there are.
    pub fn obstacle_count(&self) -> usize {
        self.obstacles.len()
    }

    /// The nearest obstacle of `key`, if one is within reach.
    pub fn nearest(&self, key: VoxelKey) -> Option<Nearest> {
        let (b, i) = block_of(key);
        self.nearest_in(self.index.get(&b).copied()?, key, i)
    }

    /// Bytes the field's storage takes.
    pub fn memory_bytes(&self) -> usize {
        self.blocks.len() * (std::mem::size_of::<[[i8; 3]; BLOCK_VOXELS]>() + 32)
            + self.obstacles.memory_bytes()
            + self.domain.as_ref().map_or(0, VoxelSet::memory_bytes)
    }

    /// Voxels within reach of an obstacle.
    pub fn covered_voxels(&self) -> usize {
        self.blocks
            .iter()
            .map(|b| b.iter().filter(|o| **o != NONE).count())
            .sum()
    }

    fn slot(&self, cursor: &mut Cursor, block: VoxelKey) -> Option<u32> {
        let made = self.blocks.len() as u32;
        let entry = cursor.entry(block);
        if entry.0 != block || (entry.1 == ABSENT && entry.2 != made) {
            *entry = (block, self.index.get(&block).copied().unwrap_or(ABSENT), made);
        }
        (entry.1 != ABSENT).then_some(entry.1)
    }

    fn nearest_with(&self, cursor: &mut Cursor, key: VoxelKey) -> Option<Nearest> {
        let (b, i) = block_of(key);
        self.nearest_in(self.slot(cursor, b)?, key, i)
    }

    /// The nearest obstacle of `key`, voxel `i` of the block at `slot`.
    fn nearest_in(&self, slot: u32, key: VoxelKey, i: usize) -> Option<Nearest> {
        let o = self.blocks[slot as usize][i];
        (o != NONE).then(|| {
            let obstacle = key.offset(i32::from(o[0]), i32::from(o[1]), i32::from(o[2]));
            Nearest {
                obstacle,
                squared_voxels: squared(key, obstacle),
            }
        })
    }

    fn set(&mut self, cursor: &mut Cursor, key: VoxelKey, obstacle: Option<VoxelKey>) {
        let (b, i) = block_of(key);
        let slot = match self.slot(cursor, b) {
            Some(slot) => slot,
            None => {
                let slot = u32::try_from(self.blocks.len()).expect("fewer than 2³² blocks");
                self.blocks.push(Box::new([NONE; BLOCK_VOXELS]));
                self.index.insert(b, slot);
                *cursor.entry(b) = (b, slot, slot + 1);
                slot
            }
        };
        let value = match obstacle {
            // Within reach, so each offset fits an i8.
            Some(o) => [(o.x - key.x) as i8, (o.y - key.y) as i8, (o.z - key.z) as i8],
            None => NONE,
        };
        let old = std::mem::replace(&mut self.blocks[slot as usize][i], value);
        if old != value
            && let Some(changes) = &mut self.changes
        {
            changes.push(key);
        }
    }

    /// Starts (or stops) noting the voxels whose nearest obstacle changes.
    pub(crate) fn track_changes(&mut self, on: bool) {
        if on != self.changes.is_some() {
            self.changes = on.then(Vec::new);
        }
    }

    /// The voxels whose nearest obstacle changed since the last call (while tracked),
    /// sorted, each once.
    pub(crate) fn take_changes(&mut self) -> Vec<VoxelKey> {
        let Some(changes) = &mut self.changes else {
            return Vec::new();
        };
        let mut out = std::mem::take(changes);
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Every voxel within reach of an obstacle, and that obstacle.
    pub(crate) fn entries(&self) -> impl Iterator<Item = (VoxelKey, VoxelKey)> + '_ {
        self.index.iter().flat_map(move |(&b, &slot)| {
            self.blocks[slot as usize]
                .iter()
                .enumerate()
                .filter(|(_, o)| **o != NONE)
                .map(move |(i, o)| {
                    let key = voxel_of(b, i);
                    (key, key.offset(i32::from(o[0]), i32::from(o[1]), i32::from(o[2])))
                })
        })
    }

    /// Makes `added` obstacles and `removed` ones not (a key in both, or already as asked,
    /// changes nothing).
    pub fn update(&mut self, added: &[VoxelKey], removed: &[VoxelKey]) {
        self.update_within(added, removed, &[], &[]);
    }

    /// As [`Self::update`], and for a field kept within a domain, `entered` voxels join
    /// it and `left` ones leave it (ignored for a field kept everywhere).
    pub fn update_within(
        &mut self,
        added: &[VoxelKey],
        removed: &[VoxelKey],
        entered: &[VoxelKey],
        left: &[VoxelKey],
    ) {
        let removed: Vec<VoxelKey> = removed
            .iter()
            .copied()
            .filter(|k| !added.contains(k) && self.obstacles.contains(*k))
            .collect();
        let added: Vec<VoxelKey> = added
            .iter()
            .copied()
            .filter(|k| !self.obstacles.contains(*k))
            .collect();
        // The removed obstacles' voxels, found with the field (and domain) as it was.
        let mut orphans: Vec<(VoxelKey, Vec<VoxelKey>)> = Vec::new();
        for &o in &removed {
            let mut own = Vec::new();
            let twice = self.wave(o, |_, _, q| {
                if q.kept && q.nearest.is_some_and(|n| n.obstacle == o) {
                    own.push(q.key);
                }
            });
            if twice {
                own.sort_unstable();
                own.dedup();
            }
            orphans.push((o, own));
        }
        let mut cursor = Cursor::default();
        let mut newcomers = Vec::new();
        if let Some(domain) = &mut self.domain {
            for &k in left {
                domain.remove(k);
            }
            for &k in entered {
                if domain.insert(k) {
                    newcomers.push(k);
                }
            }
            for &k in left {
                if !self.domain.as_ref().is_some_and(|d| d.contains(k)) {
                    self.set(&mut cursor, k, None);
                }
            }
        }
        for &o in &removed {
            self.obstacles.remove(o);
        }
        for &s in &added {
            self.obstacles.insert(s);
        }
        // Each orphan's nearest among the obstacles now.
        let mut pending: FxHashSet<VoxelKey> = FxHashSet::default();
        for (_, own) in &mut orphans {
            own.retain(|q| self.keeps(*q));
            for &q in own.iter() {
                self.set(&mut cursor, q, None);
                pending.insert(q);
            }
        }
        for (o, own) in &orphans {
            self.refill(*o, own, &mut pending);
        }
        // Voxels new to the domain, by a search in order of distance.
        for &k in &newcomers {
            let nearest = self.search(k);
            self.set(&mut cursor, k, nearest);
        }
        // Each new obstacle takes the voxels it is nearest to.
        for &s in &added {
            let reach_sq = self.reach_sq;
            self.wave(s, |field, cursor, q| {
                if q.kept && q.to_site <= reach_sq && q.nearest.is_none_or(|n| q.to_site < n.squared_voxels) {
                    field.set(cursor, q.key, Some(s));
                }
            });
        }
    }

    /// Whether distances are kept at `key`.
    fn keeps(&self, key: VoxelKey) -> bool {
        self.domain.as_ref().is_none_or(|d| d.contains(key))
    }

    /// The nearest obstacle of `key` within reach, searched block by block in order of
    /// distance (ties: the smallest key).
    fn search(&self, key: VoxelKey) -> Option<VoxelKey> {
        self.search_from(key, None)
    }

    /// As [`Self::search`], starting from a known obstacle `best` (at its squared distance),
    /// so that only blocks nearer than it are looked in.
    fn search_from(&self, key: VoxelKey, mut best: Option<(i32, VoxelKey)>) -> Option<VoxelKey> {
        let (home, _) = block_of(key);
        for &(offset, least) in &self.search_order {
            if best.is_some_and(|(d, _)| least > d) {
                break;
            }
            let b = home.offset(offset.x, offset.y, offset.z);
            for o in self.obstacles.in_block(b) {
                let d = squared(key, o);
                if d <= self.reach_sq && best.is_none_or(|best| (d, o) < best) {
                    best = Some((d, o));
                }
            }
        }
        best.map(|(_, o)| o)
    }

    /// Visits the voxels of `site`'s cell and of a band around it, each with what the field
    /// holds there (read before the visit changes it), voxel by voxel while the wave is
    /// small (a site among others has a thin cell), then, past [`VOXEL_WAVE_LIMIT`],
    /// block by block (a site alone has a ball of 2 million voxels at 80 voxels' reach:
    /// scanning a block costs a tenth of walking it). The visits must bear being repeated:
    /// a wave that turns to blocks visits the voxels it had visited again, and says so.
    fn wave(&mut self, site: VoxelKey, mut visit: impl FnMut(&mut Self, &mut Cursor, WaveVoxel)) -> bool {
        let turned = !self.wave_voxels(site, &mut visit);
        if turned {
            self.wave_blocks(site, &mut visit);
        }
        turned
    }

    /// Whether `q` is within reach of `site` and within [`LINE_SLACK`] of the half-space
    /// of points at least as near `site` as `q`'s obstacle (any `q` without one).
    fn near_cell(&self, cursor: &mut Cursor, q: VoxelKey, site: VoxelKey) -> bool {
        let to_site = squared(q, site);
        to_site <= self.reach_sq && spreads(site, to_site, self.nearest_with(cursor, q))
    }

    /// Visits, from `site`, every voxel [`Self::near_cell`] admits that a path of such
    /// face neighbours reaches, unless that is more than [`VOXEL_WAVE_LIMIT`] voxels: then
    /// false, having visited some of them.
    fn wave_voxels(
        &mut self,
        site: VoxelKey,
        visit: &mut impl FnMut(&mut Self, &mut Cursor, WaveVoxel),
    ) -> bool {
        // Seen voxels, one bit each in the cube of the reach around the site.
        let (reach, side) = (self.reach, 2 * self.reach + 1);
        let mut seen = std::mem::take(&mut self.seen);
        seen.words.resize((side * side * side) as usize / 64 + 1, 0);
        let mut mark = |k: VoxelKey| {
            if (k.x - site.x).abs() > reach || (k.y - site.y).abs() > reach || (k.z - site.z).abs() > reach {
                return false;
            }
            seen.mark(
                ((k.x - site.x + reach) + side * ((k.y - site.y + reach) + side * (k.z - site.z + reach)))
                    as usize,
            )
        };
        let mut queue = VecDeque::from([site]);
        mark(site);
        let mut cursor = Cursor::default();
        let mut visited = 0;
        while let Some(key) = queue.pop_front() {
            visited += 1;
            if visited > VOXEL_WAVE_LIMIT {
                break;
            }
            let voxel = WaveVoxel {
                key,
                kept: self.keeps(key),
                to_site: squared(key, site),
                nearest: self.nearest_with(&mut cursor, key),
            };
            visit(self, &mut cursor, voxel);
            for r in key.face_neighbours() {
                // A voxel the test turns away stays as it is through this wave (the
                // wave changes only voxels it enters): it is tested once.
                let admitted = self.keeps(r) || squared(r, site) <= 3;
                if mark(r) && admitted && self.near_cell(&mut cursor, r, site) {
                    queue.push_back(r);
                }
            }
        }
        seen.clear();
        self.seen = seen;
        visited <= VOXEL_WAVE_LIMIT
    }

    /// Visits every voxel of every block that a wave from `site` reaches, with what the
    /// field holds there (read before the visit changes it). The wave goes from a block
    /// to its face neighbours when one of its voxels `q` (kept, or within √3 of the site)
    /// is within reach of the site and [`LINE_SLACK`] of the half-space of points at least
    /// as near the site as `q`'s obstacle: as every block whose cube meets the site's
    /// cell (within reach) does, and those blocks are face-connected, the cell being
    /// convex. A block is visited at most once.
    fn wave_blocks(&mut self, site: VoxelKey, visit: &mut impl FnMut(&mut Self, &mut Cursor, WaveVoxel)) {
        // Blocks that can hold a voxel within reach (and the slack) of the site.
        let span = self.reach / BLOCK + 2;
        let side = 2 * span + 1;
        let (home, _) = block_of(site);
        let mut seen = std::mem::take(&mut self.seen);
        seen.words.resize((side * side * side) as usize / 64 + 1, 0);
        let mut mark = |b: VoxelKey| {
            let (x, y, z) = (b.x - home.x + span, b.y - home.y + span, b.z - home.z + span);
            if !(0..side).contains(&x) || !(0..side).contains(&y) || !(0..side).contains(&z) {
                return false;
            }
            seen.mark((x + side * (y + side * z)) as usize)
        };
        let within = (f64::from(self.reach) + LINE_SLACK).powi(2);
        let mut queue = VecDeque::from([home]);
        mark(home);
        let mut cursor = Cursor::default();
        while let Some(b) = queue.pop_front() {
            let slot = self.slot(&mut cursor, b);
            let kept_bits = self
                .domain
                .as_ref()
                .map(|d| d.block(b).copied().unwrap_or([0; 8]));
            let mut spreads = false;
            for i in 0..BLOCK_VOXELS {
                let key = voxel_of(b, i);
                let to_site = squared(key, site);
                if f64::from(to_site) > within {
                    continue;
                }
                let kept = kept_bits.is_none_or(|bits| bits[i / 64] >> (i % 64) & 1 == 1);
                let nearest = slot.and_then(|slot| self.nearest_in(slot, key, i));
                spreads = spreads || ((kept || to_site <= 3) && self::spreads(site, to_site, nearest));
                visit(
                    self,
                    &mut cursor,
                    WaveVoxel {
                        key,
                        kept,
                        to_site,
                        nearest,
                    },
                );
            }
            if spreads {
                for n in b.face_neighbours() {
                    if mark(n) {
                        queue.push_back(n);
                    }
                }
            }
        }
        seen.clear();
        self.seen = seen;
    }

    /// Gives each voxel of `orphans` (the voxels removed obstacle `o` was nearest to, in
    /// the wave's order from `o`, or by key) its nearest obstacle now. That obstacle `t`, if within
    /// reach of `q`, is within `|q − o| + reach` of `o`: the candidates are the obstacles
    /// that near `o`, sorted by their distance to it. For each `q` a face neighbour's
    /// obstacle bounds the answer by `b`, so only candidates `|o − t|` within `b` of
    /// `|o − q|` can be nearer (the triangle inequality): the search is exact.
    /// `pending` holds the orphans not yet given one.
    fn refill(&mut self, o: VoxelKey, orphans: &[VoxelKey], pending: &mut FxHashSet<VoxelKey>) {
        // Gathered the first time an orphan needs them.
        let mut candidates: Option<Vec<(f64, VoxelKey)>> = None;
        let mut cursor = Cursor::default();
        for &q in orphans {
            pending.remove(&q);
            // The best bound a settled face neighbour's obstacle gives.
            let mut best: Option<(i32, VoxelKey)> = None;
            for r in q.face_neighbours() {
                if pending.contains(&r) {
                    continue;
                }
                if let Some(n) = self.nearest_with(&mut cursor, r) {
                    let d = squared(q, n.obstacle);
                    if d <= self.reach_sq && best.is_none_or(|b| (d, n.obstacle) < b) {
                        best = Some((d, n.obstacle));
                    }
                }
            }
            let best = match best {
                // Near obstacles: the blocks within the bound, in order of distance.
                Some((d, _)) if d <= NEAR_SEARCH_SQ => self.search_from(q, best),
                _ => {
                    let candidates = candidates.get_or_insert_with(|| self.candidates_near(o, orphans));
                    let to_o = f64::from(squared(q, o)).sqrt();
                    let bound = f64::from(best.map_or(self.reach_sq, |(d, _)| d)).sqrt() + 1e-9;
                    let from = candidates.partition_point(|(r, _)| *r < to_o - bound);
                    let mut best = best;
                    for &(r, t) in &candidates[from..] {
                        if r > to_o + bound {
                            break;
                        }
                        let d = squared(q, t);
                        if d <= self.reach_sq && best.is_none_or(|b| (d, t) < b) {
                            best = Some((d, t));
                        }
                    }
                    best.map(|(_, t)| t)
                }
            };
            self.set(&mut cursor, q, best);
        }
    }

    /// The obstacles that can be nearest to a voxel `o` was nearest to, by their distance
    /// to `o`: within `|q − o| + reach` of it.
    fn candidates_near(&self, o: VoxelKey, orphans: &[VoxelKey]) -> Vec<(f64, VoxelKey)> {
        let farthest = orphans.iter().map(|q| squared(*q, o)).max().unwrap_or(0);
        let radius = f64::from(farthest).sqrt() + f64::from(self.reach) + 1.0;
        let mut candidates: Vec<(f64, VoxelKey)> = self
            .obstacles_within(o, radius)
            .map(|t| (f64::from(squared(t, o)).sqrt(), t))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        candidates
    }

    /// The obstacles within `radius` voxels of `centre` (and a few beyond: whole blocks).
    fn obstacles_within(&self, centre: VoxelKey, radius: f64) -> impl Iterator<Item = VoxelKey> + '_ {
        let (home, _) = block_of(centre);
        let blocks = (radius / f64::from(BLOCK)).ceil() as i32 + 1;
        let near = move |b: VoxelKey| {
            let least = block_gap(b.x - home.x).pow(2)
                + block_gap(b.y - home.y).pow(2)
                + block_gap(b.z - home.z).pow(2);
            f64::from(least) <= radius * radius
        };
        let span = 2 * blocks + 1;
        let by_block = (span * span * span) as usize <= self.obstacles.block_count() * 4;
        // Few obstacle blocks: walk them; many: walk the blocks around the centre.
        let listed: Vec<VoxelKey> = if by_block {
            let mut v = Vec::new();
            for z in -blocks..=blocks {
                for y in -blocks..=blocks {
                    for x in -blocks..=blocks {
                        let b = home.offset(x, y, z);
                        if near(b) && self.obstacles.block(b).is_some() {
                            v.push(b);
                        }
                    }
                }
            }
            v
        } else {
            self.obstacles.blocks().filter(|b| near(*b)).collect()
        };
        listed.into_iter().flat_map(move |b| self.obstacles.in_block(b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    /// The nearest obstacle's squared distance by brute force, within reach.
    fn brute(obstacles: &VoxelSet, key: VoxelKey, reach_sq: i32) -> Option<i32> {
        obstacles
            .iter()
            .map(|o| squared(key, o))
            .filter(|d| *d <= reach_sq)
            .min()
    }

    fn check(field: &DistanceField, extent: i32, context: &str) {
        let r = field.reach();
        for z in -r..extent + r {
            for y in -r..extent + r {
                for x in -r..extent + r {
                    let k = VoxelKey::new(x, y, z);
                    let want = brute(&field.obstacles, k, field.reach_sq);
                    let got = field.nearest(k);
                    assert_eq!(got.map(|n| n.squared_voxels), want, "{context}: voxel {k:?}");
                    if let Some(n) = got {
                        assert!(
                            field.is_obstacle(n.obstacle),
                            "{context}: {k:?} points at no obstacle"
                        );
                    }
                }
            }
        }
    }

    fn random_keys(rng: &mut SeededRng, extent: i32, n: usize) -> Vec<VoxelKey> {
        let mut coordinate = || (rng.uniform() * f64::from(extent)) as i32;
        (0..n)
            .map(|_| VoxelKey::new(coordinate(), coordinate(), coordinate()))
            .collect()
    }

    #[test]
    fn random_maps_equal_brute_force() {
        // Dense and sparse: a few far-apart obstacles make the long, thin Voronoi cells
        // whose grid points a one-site wave misses.
        for seed in 0..20 {
            let mut rng = SeededRng::new(seed);
            let (reach, extent, count) = if seed % 2 == 0 {
                (3 + (seed % 5) as i32, 14, 1 + (rng.uniform() * 60.0) as usize)
            } else {
                (12 + (seed % 7) as i32, 24, 2 + (rng.uniform() * 10.0) as usize)
            };
            let mut field = DistanceField::new(reach).unwrap();
            field.update(&random_keys(&mut rng, extent, count), &[]);
            check(&field, extent, &format!("seed {seed}"));
        }
    }

    #[test]
    fn random_sequences_that_add_and_clear_equal_brute_force() {
        for seed in 0..200 {
            let mut rng = SeededRng::new(1000 + seed);
            let (reach, extent) = if seed % 4 == 3 {
                (10, 16)
            } else {
                (2 + (seed % 6) as i32, 10)
            };
            let mut field = DistanceField::new(reach).unwrap();
            for step in 0..6 {
                let n = (rng.uniform() * 12.0) as usize;
                let added = random_keys(&mut rng, extent, n);
                let present: Vec<VoxelKey> = field.obstacles.iter().collect();
                let removed: Vec<VoxelKey> = present.into_iter().filter(|_| rng.uniform() < 0.4).collect();
                field.update(&added, &removed);
                check(&field, extent, &format!("seed {seed}, step {step}"));
            }
        }
    }

    /// The non-free voxels with a free 26-neighbour.
    fn border(free: &FxHashSet<VoxelKey>) -> FxHashSet<VoxelKey> {
        let mut out = FxHashSet::default();
        for k in free {
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let n = k.offset(dx, dy, dz);
                        if !free.contains(&n) {
                            out.insert(n);
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn within_free_space_it_is_the_distance_to_the_nearest_voxel_not_free() {
        for seed in 0..60 {
            let mut rng = SeededRng::new(5000 + seed);
            let reach = 2 + (seed % 7) as i32;
            let extent = 12;
            let mut field = DistanceField::within_domain(reach).unwrap();
            let mut free: FxHashSet<VoxelKey> = FxHashSet::default();
            let mut sites: FxHashSet<VoxelKey> = FxHashSet::default();
            for step in 0..5 {
                // Free space grows in boxes (as rays clear it) and loses single voxels.
                let mut next = free.clone();
                for _ in 0..3 {
                    let c = random_keys(&mut rng, extent, 1)[0];
                    let (a, b, h) = (
                        (rng.uniform() * 5.0) as i32,
                        (rng.uniform() * 5.0) as i32,
                        (rng.uniform() * 3.0) as i32,
                    );
                    for x in 0..=a {
                        for y in 0..=b {
                            for z in 0..=h {
                                next.insert(c.offset(x, y, z));
                            }
                        }
                    }
                }
                let gone: Vec<VoxelKey> = next.iter().copied().filter(|_| rng.uniform() < 0.08).collect();
                for k in gone {
                    next.remove(&k);
                }
                let next_sites = border(&next);
                let added: Vec<VoxelKey> = next_sites.difference(&sites).copied().collect();
                let removed: Vec<VoxelKey> = sites.difference(&next_sites).copied().collect();
                let entered: Vec<VoxelKey> = next.difference(&free).copied().collect();
                let left: Vec<VoxelKey> = free.difference(&next).copied().collect();
                field.update_within(&added, &removed, &entered, &left);
                free = next;
                sites = next_sites;
                for &p in &free {
                    // Brute force over every voxel that is not free, near enough.
                    let mut want: Option<i32> = None;
                    for z in -reach..=reach {
                        for y in -reach..=reach {
                            for x in -reach..=reach {
                                let q = p.offset(x, y, z);
                                let d = squared(p, q);
                                if d <= field.reach_sq && !free.contains(&q) && want.is_none_or(|w| d < w) {
                                    want = Some(d);
                                }
                            }
                        }
                    }
                    let got = field.nearest(p).map(|n| n.squared_voxels);
                    assert_eq!(got, want, "seed {seed}, step {step}, voxel {p:?}");
                }
            }
        }
    }

    #[test]
    fn a_reach_past_an_i8_offset_is_refused() {
        assert_eq!(DistanceField::new(127).unwrap_err().field, "max_distance");
        assert_eq!(DistanceField::new(0).unwrap_err().field, "max_distance");
    }
}
