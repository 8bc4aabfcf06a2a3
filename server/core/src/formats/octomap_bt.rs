//! OctoMap's binary tree format (`.bt`), as `shared/design/FORMATS.md` describes it:
//! read by octovis, octomap_server and Debian's `octomap-tools`.
//!
//! Voxels become leaves of a depth-16 octree (`key = floor(coord / res) + 32768`); eight
//! sibling leaves of one state are pruned into their parent, recursively. The body is the
//! tree depth first, parent before children, two bytes per inner node with two bits per
//! child: `00` unknown, `01` free leaf, `10` occupied leaf, `11` inner node.

use std::io::{self, Write};

use crate::mapping::{VoxelKey, VoxelState};

const DEPTH: u32 = 16;
const KEY_OFFSET: i32 = 32768;

#[derive(Debug)]
enum Node {
    Leaf(VoxelState),
    Inner(Box<[Option<Node>; 8]>),
}

/// Interleaves the 16-bit OctoMap keys so that sorting by code is depth-first child order.
fn morton(key: VoxelKey) -> u64 {
    let k = [key.x + KEY_OFFSET, key.y + KEY_OFFSET, key.z + KEY_OFFSET].map(|v| v as u64);
    (0..DEPTH).fold(0, |code, b| {
        code | ((k[0] >> b & 1) | (k[1] >> b & 1) << 1 | (k[2] >> b & 1) << 2) << (3 * b)
    })
}

fn child_at(code: u64, depth: u32) -> usize {
    (code >> (3 * (DEPTH - 1 - depth)) & 7) as usize
}

fn build(items: &[(u64, VoxelState)], depth: u32) -> Node {
    if depth == DEPTH {
        return Node::Leaf(items[0].1);
    }
    let mut children: [Option<Node>; 8] = Default::default();
    let mut start = 0;
    while start < items.len() {
        let c = child_at(items[start].0, depth);
        let end = start
            + items[start..]
                .iter()
                .take_while(|(code, _)| child_at(*code, depth) == c)
                .count();
        children[c] = Some(build(&items[start..end], depth + 1));
        start = end;
    }
    // Prune eight equal leaves into one (never the root, which must stay an inner node).
    if depth > 0
        && let Some(Node::Leaf(first)) = &children[0]
        && children
            .iter()
            .all(|c| matches!(c, Some(Node::Leaf(s)) if s == first))
    {
        return Node::Leaf(*first);
    }
    Node::Inner(Box::new(children))
}

fn count(node: &Node) -> usize {
    match node {
        Node::Leaf(_) => 1,
        Node::Inner(children) => 1 + children.iter().flatten().map(count).sum::<usize>(),
    }
}

fn write_node(out: &mut impl Write, node: &Node) -> io::Result<()> {
    let Node::Inner(children) = node else {
        return Ok(());
    };
    let mut bytes = [0u8; 2];
    for (i, child) in children.iter().enumerate() {
        let code = match child {
            None => 0b00,
            Some(Node::Leaf(VoxelState::Free)) => 0b01,
            Some(Node::Leaf(_)) => 0b10,
            Some(Node::Inner(_)) => 0b11,
        };
        bytes[i / 4] |= code << (2 * (i % 4));
    }
    out.write_all(&bytes)?;
    for child in children.iter().flatten() {
        write_node(out, child)?;
    }
    Ok(())
}

/// Writes voxels (each key once; states occupied or free — unknown voxels are left out)
/// as a pruned `.bt` octree of resolution `resolution` metres.
pub fn write(
    out: &mut impl Write,
    resolution: f64,
    voxels: impl IntoIterator<Item = (VoxelKey, VoxelState)>,
) -> io::Result<()> {
    let root = tree(voxels)?;
    let size = root.as_ref().map_or(0, count);
    write!(
        out,
        "# Octomap OcTree binary file\n# written by seamap\nid OcTree\nsize {size}\nres {resolution}\ndata\n"
    )?;
    if let Some(root) = &root {
        write_node(out, root)?;
    }
    Ok(())
}

/// The tree alone, as OctoMap's `writeBinaryData` writes it: a `.bt` file's body, what an
/// `octomap_msgs/Octomap` message (binary, id `OcTree`) carries.
pub fn write_binary_data(
    out: &mut impl Write,
    voxels: impl IntoIterator<Item = (VoxelKey, VoxelState)>,
) -> io::Result<()> {
    if let Some(root) = tree(voxels)? {
        write_node(out, &root)?;
    }
    Ok(())
}

fn tree(voxels: impl IntoIterator<Item = (VoxelKey, VoxelState)>) -> io::Result<Option<Node>> {
    let mut items: Vec<(u64, VoxelState)> = voxels
        .into_iter()
        .filter(|(_, s)| *s != VoxelState::Unknown)
        .map(|(k, s)| {
            let inside = |v: i32| (-KEY_OFFSET..KEY_OFFSET).contains(&v);
            if inside(k.x) && inside(k.y) && inside(k.z) {
                Ok((morton(k), s))
            } else {
                Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("voxel {k:?} is outside OctoMap's 16-bit key range"),
                ))
            }
        })
        .collect::<io::Result<_>>()?;
    items.sort_by_key(|(code, _)| *code);
    Ok((!items.is_empty()).then(|| build(&items, 0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_the_worked_example_of_the_real_library() {
        // FORMATS.md: res 0.1, occupied voxel at (0.05, 0.05, 0.05), free at (−0.05, 0.05, 0.05).
        let mut bytes = Vec::new();
        write(
            &mut bytes,
            0.1,
            [
                (VoxelKey::new(0, 0, 0), VoxelState::Occupied),
                (VoxelKey::new(-1, 0, 0), VoxelState::Free),
            ],
        )
        .unwrap();
        let text_end = bytes.windows(5).position(|w| w == b"data\n").unwrap() + 5;
        let header = std::str::from_utf8(&bytes[..text_end]).unwrap();
        assert!(header.starts_with("# Octomap OcTree binary file\n"));
        assert!(
            header.contains("\nsize 33\n") && header.contains("\nres 0.1\n"),
            "{header}"
        );
        let mut expected = vec![0x00, 0xF0];
        expected.extend([0x0C, 0x00].repeat(14));
        expected.extend([0x04, 0x00]);
        expected.extend([0x03, 0x00].repeat(14));
        expected.extend([0x02, 0x00]);
        assert_eq!(&bytes[text_end..], &expected[..]);
    }

    #[test]
    fn eight_equal_siblings_are_pruned_into_one_leaf() {
        let cube: Vec<(VoxelKey, VoxelState)> = (0..8)
            .map(|i| (VoxelKey::new(i & 1, i >> 1 & 1, i >> 2 & 1), VoxelState::Occupied))
            .collect();
        let mut pruned = Vec::new();
        write(&mut pruned, 0.1, cube.clone()).unwrap();
        // One path of 15 inner nodes below the root, ending in a leaf of 2 × 2 × 2 voxels.
        assert!(String::from_utf8_lossy(&pruned).contains("\nsize 16\n"));
        let mut mixed = cube;
        mixed[3].1 = VoxelState::Free;
        let mut unpruned = Vec::new();
        write(&mut unpruned, 0.1, mixed).unwrap();
        assert!(String::from_utf8_lossy(&unpruned).contains("\nsize 24\n"));
    }
}
