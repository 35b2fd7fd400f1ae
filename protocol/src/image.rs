//! Image transfer in chunks that fit any frame limit.
//!
//! A rover sends an image (for an approval task, say) as [`ImageChunk`]s of
//! [`IMAGE_CHUNK_LEN`] bytes, every chunk but the last full. The executive's
//! [`Reassembler`] (with `std`) puts them back together, refuses chunks that contradict
//! what it already has, and forgets images that stop making progress.

use crate::message::{IMAGE_CHUNK_LEN, ImageChunk};

/// Why an image cannot be split into chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageTooLarge;

impl core::fmt::Display for ImageTooLarge {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "image too large for transfer: at most {} bytes",
            u16::MAX as usize * IMAGE_CHUNK_LEN
        )
    }
}

impl core::error::Error for ImageTooLarge {}

/// Number of chunks an image of `len` bytes travels in (an empty image is one chunk).
pub fn chunk_count(len: usize) -> usize {
    len.div_ceil(IMAGE_CHUNK_LEN).max(1)
}

/// Splits `data` into the chunks of image `image`.
pub fn split(
    image: u32,
    data: &[u8],
) -> Result<impl Iterator<Item = ImageChunk> + '_, ImageTooLarge> {
    let count = u16::try_from(chunk_count(data.len())).map_err(|_| ImageTooLarge)?;
    let total_len = u32::try_from(data.len()).map_err(|_| ImageTooLarge)?;
    Ok((0..count).map(move |index| {
        let start = usize::from(index) * IMAGE_CHUNK_LEN;
        let end = (start + IMAGE_CHUNK_LEN).min(data.len());
        let mut bytes = heapless::Vec::new();
        // A slice of at most IMAGE_CHUNK_LEN bytes always fits.
        let _ = bytes.extend_from_slice(&data[start..end]);
        ImageChunk {
            image,
            index,
            count,
            total_len,
            data: bytes,
        }
    }))
}

/// Why a chunk was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ChunkError {
    /// The image is larger than this reassembler accepts.
    TooLarge,
    /// `count` does not match `total_len`, or the index is out of range.
    BadLayout,
    /// The chunk's length is not what its index and the image length require.
    WrongLength,
    /// `count` or `total_len` differ from the image's earlier chunks.
    Inconsistent,
    /// The chunk was already received with different bytes.
    Conflicting,
}

impl core::fmt::Display for ChunkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::TooLarge => "image larger than the configured limit",
            Self::BadLayout => "chunk count does not match the image length or index",
            Self::WrongLength => "chunk length does not match its place in the image",
            Self::Inconsistent => "chunk disagrees with earlier chunks of the same image",
            Self::Conflicting => "chunk repeated with different bytes",
        })
    }
}

impl core::error::Error for ChunkError {}

/// Checks a chunk on its own: layout and length.
pub fn check_chunk(chunk: &ImageChunk) -> Result<(), ChunkError> {
    let total = chunk.total_len as usize;
    if chunk_count(total) != usize::from(chunk.count) || chunk.index >= chunk.count {
        return Err(ChunkError::BadLayout);
    }
    let start = usize::from(chunk.index) * IMAGE_CHUNK_LEN;
    let expected = (total - start.min(total)).min(IMAGE_CHUNK_LEN);
    if chunk.data.len() != expected {
        return Err(ChunkError::WrongLength);
    }
    Ok(())
}

#[cfg(feature = "std")]
mod reassembler;

#[cfg(feature = "std")]
pub use reassembler::{Reassembler, ReassemblerStats};
