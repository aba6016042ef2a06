//! The state layout: named blocks of the error state, each with its dimension and its offset in
//! the covariance, built at run time from the scenario (OpenVINS-style "each block knows its
//! offset"). Measurements and process models refer to blocks by typed [`BlockId`] handles,
//! never by magic offsets.
//!
//! Blocks may be added and removed during a run ([`crate::Filter::add_block`],
//! [`crate::Filter::remove_block`]). A handle is a key that is never reused in its layout: the
//! handles of the blocks that remain stay valid across a removal (their offsets change, their
//! handles do not), and the handle of a removed block is *stale* — [`StateLayout::get`] returns
//! [`LayoutError::StaleBlock`] for it, and [`StateLayout::block`] panics naming it, never
//! answering with another block's offset.

use std::fmt;

/// Position value of a removed block in [`StateLayout`]'s handle table.
const REMOVED: usize = usize::MAX;

/// A handle to one block of a [`StateLayout`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BlockId(usize);

impl BlockId {
    /// The block's key: its rank of addition to its layout (0-based), never reused. For a
    /// layout whose blocks were never removed it is also the block's position.
    pub fn index(self) -> usize {
        self.0
    }
}

/// One block of the error state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Block {
    /// Unique name, e.g. `"pos"`, `"gyro_bias"`.
    pub name: String,
    /// Dimension of the block.
    pub dim: usize,
    /// Offset of the block's first component in the error-state vector and the covariance.
    pub offset: usize,
}

impl Block {
    /// The index range of the block in the error-state vector.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.dim
    }
}

/// Errors building or changing a layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// Two blocks with the same name.
    #[error("state block '{0}' is declared twice")]
    DuplicateBlock(String),
    /// A block of dimension zero.
    #[error("state block '{0}' has dimension 0")]
    EmptyBlock(String),
    /// A block that a model needs is not in the layout.
    #[error("state block '{0}' is not in the state layout (blocks: {1})")]
    MissingBlock(String, String),
    /// A handle of a block that was removed (or of another layout).
    #[error("stale state block handle #{0}: the block was removed from the layout ({1})")]
    StaleBlock(usize, String),
}

/// The ordered list of error-state blocks.
///
/// ```
/// use estimator_core::StateLayout;
/// let mut layout = StateLayout::new();
/// let pos = layout.add("pos", 3).unwrap();
/// let bias = layout.add("gyro_bias", 3).unwrap();
/// assert_eq!(layout.dim(), 6);
/// assert_eq!(layout.block(bias).offset, 3);
/// assert_eq!(layout.find("pos"), Some(pos));
/// // Removing a block shifts the offsets of the blocks after it; their handles stay valid.
/// layout.remove(pos).unwrap();
/// assert_eq!(layout.block(bias).offset, 0);
/// assert!(layout.get(pos).is_err());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StateLayout {
    blocks: Vec<Block>,
    /// The handle of each block of `blocks`, parallel to it.
    ids: Vec<BlockId>,
    /// Position in `blocks` of every handle ever issued (`REMOVED` once removed).
    positions: Vec<usize>,
    dim: usize,
    /// Incremented at every change (add or remove).
    revision: u64,
}

impl StateLayout {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a block and returns its handle.
    pub fn add(&mut self, name: &str, dim: usize) -> Result<BlockId, LayoutError> {
        if dim == 0 {
            return Err(LayoutError::EmptyBlock(name.to_string()));
        }
        if self.find(name).is_some() {
            return Err(LayoutError::DuplicateBlock(name.to_string()));
        }
        let id = BlockId(self.positions.len());
        self.positions.push(self.blocks.len());
        self.blocks.push(Block { name: name.to_string(), dim, offset: self.dim });
        self.ids.push(id);
        self.dim += dim;
        self.revision += 1;
        Ok(id)
    }

    /// Removes a block: the blocks after it move down by its dimension (their handles stay
    /// valid), its handle becomes stale. Returns the block as it was (with its old offset).
    pub fn remove(&mut self, id: BlockId) -> Result<Block, LayoutError> {
        let pos = self.position(id)?;
        let removed = self.blocks.remove(pos);
        self.ids.remove(pos);
        self.positions[id.0] = REMOVED;
        for (b, bid) in self.blocks[pos..].iter_mut().zip(&self.ids[pos..]) {
            b.offset -= removed.dim;
            self.positions[bid.0] -= 1;
        }
        self.dim -= removed.dim;
        self.revision += 1;
        Ok(removed)
    }

    /// Position of a live handle in `blocks`.
    fn position(&self, id: BlockId) -> Result<usize, LayoutError> {
        match self.positions.get(id.0) {
            Some(&p) if p != REMOVED => Ok(p),
            _ => Err(LayoutError::StaleBlock(id.0, self.to_string())),
        }
    }

    /// Total dimension of the error state.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// True when the layout has no block.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// How many times the layout changed (blocks added or removed); a cache of offsets is
    /// valid while this is unchanged.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Whether `id` is a live handle of this layout.
    pub fn contains(&self, id: BlockId) -> bool {
        matches!(self.positions.get(id.0), Some(&p) if p != REMOVED)
    }

    /// The block behind a handle, or [`LayoutError::StaleBlock`] when it was removed.
    pub fn get(&self, id: BlockId) -> Result<&Block, LayoutError> {
        self.position(id).map(|p| &self.blocks[p])
    }

    /// The block behind a handle.
    ///
    /// # Panics
    ///
    /// On a stale handle (a removed block), with the message of [`LayoutError::StaleBlock`];
    /// use [`get`](Self::get) where a handle may be stale.
    pub fn block(&self, id: BlockId) -> &Block {
        match self.position(id) {
            Ok(p) => &self.blocks[p],
            Err(e) => panic!("{e}"),
        }
    }

    /// Offset of a block (panics on a stale handle, as [`block`](Self::block)).
    pub fn offset(&self, id: BlockId) -> usize {
        self.block(id).offset
    }

    /// Looks a block up by name.
    pub fn find(&self, name: &str) -> Option<BlockId> {
        self.blocks.iter().position(|b| b.name == name).map(|p| self.ids[p])
    }

    /// Looks a block up by name, with an error listing the available blocks.
    pub fn require(&self, name: &str) -> Result<BlockId, LayoutError> {
        self.find(name).ok_or_else(|| LayoutError::MissingBlock(name.to_string(), self.names().join(", ")))
    }

    /// All blocks in order.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// The handles of all blocks, in the order of [`blocks`](Self::blocks).
    pub fn ids(&self) -> &[BlockId] {
        &self.ids
    }

    /// Block names in order.
    pub fn names(&self) -> Vec<&str> {
        self.blocks.iter().map(|b| b.name.as_str()).collect()
    }

    /// The block that holds component `index` of the error state, and the component's index
    /// inside that block.
    pub fn locate(&self, index: usize) -> Option<(&Block, usize)> {
        self.blocks.iter().find(|b| b.range().contains(&index)).map(|b| (b, index - b.offset))
    }
}

impl fmt::Display for StateLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> =
            self.blocks.iter().map(|b| format!("{}[{}..{}]", b.name, b.offset, b.offset + b.dim)).collect();
        write!(f, "{} states: {}", self.dim, parts.join(" "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_accumulate_and_names_are_unique() {
        let mut l = StateLayout::new();
        let a = l.add("pos", 3).unwrap();
        let b = l.add("vel", 3).unwrap();
        let c = l.add("odo_scale", 1).unwrap();
        assert_eq!((l.offset(a), l.offset(b), l.offset(c)), (0, 3, 6));
        assert_eq!(l.dim(), 7);
        assert_eq!(l.add("vel", 3), Err(LayoutError::DuplicateBlock("vel".into())));
        assert_eq!(l.add("x", 0), Err(LayoutError::EmptyBlock("x".into())));
        let (blk, i) = l.locate(4).unwrap();
        assert_eq!((blk.name.as_str(), i), ("vel", 1));
        assert!(l.require("att").unwrap_err().to_string().contains("pos, vel, odo_scale"));
    }

    /// A removal shifts the later offsets, keeps the other handles, makes its own stale, and a
    /// block added afterwards gets a new handle (never the stale one).
    #[test]
    fn removal_keeps_the_other_handles_and_stales_its_own() {
        let mut l = StateLayout::new();
        let a = l.add("a", 2).unwrap();
        let b = l.add("b", 3).unwrap();
        let c = l.add("c", 1).unwrap();
        let r0 = l.revision();
        let removed = l.remove(b).unwrap();
        assert_eq!((removed.name.as_str(), removed.offset, removed.dim), ("b", 2, 3));
        assert_eq!((l.offset(a), l.offset(c), l.dim(), l.len()), (0, 2, 3, 2));
        assert_eq!(l.revision(), r0 + 1);
        assert!(matches!(l.get(b), Err(LayoutError::StaleBlock(1, _))), "{:?}", l.get(b));
        assert!(!l.contains(b) && l.contains(c));
        assert!(matches!(l.remove(b), Err(LayoutError::StaleBlock(..))));
        let d = l.add("b", 2).unwrap();
        assert_ne!(d, b);
        assert!(l.get(b).is_err());
        assert_eq!((l.offset(d), l.find("b"), l.find("c")), (3, Some(d), Some(c)));
        assert_eq!(l.ids(), &[a, c, d]);
        let p = std::panic::catch_unwind(|| l.block(b).offset).unwrap_err();
        let msg = p.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("stale state block handle #1"), "{msg}");
    }
}
