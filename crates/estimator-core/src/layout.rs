//! The state layout: named blocks of the error state, each with its dimension and its offset in
//! the covariance, built at run time from the scenario (OpenVINS-style "each block knows its
//! offset"). Measurements and process models refer to blocks by typed [`BlockId`] handles,
//! never by magic offsets.

use std::fmt;

/// A handle to one block of a [`StateLayout`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BlockId(usize);

impl BlockId {
    /// Index of the block in its layout (0-based, in insertion order).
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

/// Errors building a layout.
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
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StateLayout {
    blocks: Vec<Block>,
    dim: usize,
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
        self.blocks.push(Block { name: name.to_string(), dim, offset: self.dim });
        self.dim += dim;
        Ok(BlockId(self.blocks.len() - 1))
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

    /// The block behind a handle.
    pub fn block(&self, id: BlockId) -> &Block {
        &self.blocks[id.0]
    }

    /// Offset of a block.
    pub fn offset(&self, id: BlockId) -> usize {
        self.blocks[id.0].offset
    }

    /// Looks a block up by name.
    pub fn find(&self, name: &str) -> Option<BlockId> {
        self.blocks.iter().position(|b| b.name == name).map(BlockId)
    }

    /// Looks a block up by name, with an error listing the available blocks.
    pub fn require(&self, name: &str) -> Result<BlockId, LayoutError> {
        self.find(name).ok_or_else(|| LayoutError::MissingBlock(name.to_string(), self.names().join(", ")))
    }

    /// All blocks in order.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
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
}
