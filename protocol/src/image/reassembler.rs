//! Puts chunked images back together on the receiving side.

use std::collections::BTreeMap;
use std::vec::Vec;

use super::{ChunkError, check_chunk};
use crate::message::{IMAGE_CHUNK_LEN, ImageChunk};

/// Counters an operator can read to see how image transfer goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReassemblerStats {
    /// Images delivered whole.
    pub completed: u64,
    /// Chunks refused.
    pub rejected_chunks: u64,
    /// Incomplete images forgotten after the timeout.
    pub timed_out: u64,
    /// Incomplete images forgotten to make room for a newer one.
    pub evicted: u64,
}

#[derive(Debug)]
struct Pending {
    count: u16,
    total_len: u32,
    data: Vec<u8>,
    received: Vec<bool>,
    missing: usize,
    last_progress_ms: u64,
}

/// Reassembles images from chunks, one reassembler per link.
#[derive(Debug)]
pub struct Reassembler {
    max_len: usize,
    timeout_ms: u64,
    max_in_flight: usize,
    pending: BTreeMap<u32, Pending>,
    stats: ReassemblerStats,
}

impl Reassembler {
    /// Accepts images up to `max_len` bytes, at most `max_in_flight` at once, and
    /// forgets an image that received no new chunk for `timeout_ms`.
    pub fn new(max_len: usize, timeout_ms: u64, max_in_flight: usize) -> Self {
        Self {
            max_len,
            timeout_ms,
            max_in_flight: max_in_flight.max(1),
            pending: BTreeMap::new(),
            stats: ReassemblerStats::default(),
        }
    }

    /// Takes one chunk received at `now_ms`; returns the whole image when this chunk
    /// completed it. A refused chunk leaves the image's other chunks in place.
    pub fn accept(
        &mut self,
        chunk: &ImageChunk,
        now_ms: u64,
    ) -> Result<Option<Vec<u8>>, ChunkError> {
        self.expire(now_ms);
        let result = self.place(chunk, now_ms);
        match &result {
            Ok(Some(_)) => self.stats.completed += 1,
            Ok(None) => {}
            Err(_) => self.stats.rejected_chunks += 1,
        }
        result
    }

    fn place(&mut self, chunk: &ImageChunk, now_ms: u64) -> Result<Option<Vec<u8>>, ChunkError> {
        check_chunk(chunk)?;
        if chunk.total_len as usize > self.max_len {
            return Err(ChunkError::TooLarge);
        }
        if !self.pending.contains_key(&chunk.image) {
            self.make_room();
            self.pending.insert(
                chunk.image,
                Pending {
                    count: chunk.count,
                    total_len: chunk.total_len,
                    data: vec![0; chunk.total_len as usize],
                    received: vec![false; usize::from(chunk.count)],
                    missing: usize::from(chunk.count),
                    last_progress_ms: now_ms,
                },
            );
        }
        let Some(p) = self.pending.get_mut(&chunk.image) else {
            return Ok(None);
        };
        if p.count != chunk.count || p.total_len != chunk.total_len {
            return Err(ChunkError::Inconsistent);
        }
        let index = usize::from(chunk.index);
        let start = index * IMAGE_CHUNK_LEN;
        let slot = &mut p.data[start..start + chunk.data.len()];
        if p.received[index] {
            return if slot == chunk.data.as_slice() {
                Ok(None)
            } else {
                Err(ChunkError::Conflicting)
            };
        }
        slot.copy_from_slice(&chunk.data);
        p.received[index] = true;
        p.missing -= 1;
        p.last_progress_ms = now_ms;
        if p.missing > 0 {
            return Ok(None);
        }
        Ok(self.pending.remove(&chunk.image).map(|p| p.data))
    }

    fn make_room(&mut self) {
        while self.pending.len() >= self.max_in_flight {
            let oldest = self
                .pending
                .iter()
                .min_by_key(|(_, p)| p.last_progress_ms)
                .map(|(id, _)| *id);
            match oldest {
                Some(id) => {
                    self.pending.remove(&id);
                    self.stats.evicted += 1;
                }
                None => break,
            }
        }
    }

    /// Forgets images that made no progress for the timeout; returns how many.
    pub fn expire(&mut self, now_ms: u64) -> usize {
        let timeout = self.timeout_ms;
        let before = self.pending.len();
        self.pending
            .retain(|_, p| now_ms.saturating_sub(p.last_progress_ms) < timeout);
        let expired = before - self.pending.len();
        self.stats.timed_out += expired as u64;
        expired
    }

    /// Images currently incomplete.
    pub fn in_flight(&self) -> usize {
        self.pending.len()
    }

    /// Counters so far.
    pub fn stats(&self) -> ReassemblerStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::split;

    fn image(len: usize) -> Vec<u8> {
        (0..len).map(|i| (i * 7 % 251) as u8).collect()
    }

    #[test]
    fn reassembles_chunks_received_in_any_order() {
        let data = image(3 * IMAGE_CHUNK_LEN + 17);
        let mut chunks: Vec<_> = split(9, &data).unwrap().collect();
        chunks.reverse();
        let mut r = Reassembler::new(1 << 20, 1000, 4);
        let mut out = None;
        for c in &chunks {
            if let Some(img) = r.accept(c, 0).unwrap() {
                out = Some(img);
            }
        }
        assert_eq!(out, Some(data));
        assert_eq!(r.in_flight(), 0);
        assert_eq!(r.stats().completed, 1);
    }

    #[test]
    fn refuses_a_chunk_that_contradicts_the_image_and_keeps_the_rest() {
        let data = image(2 * IMAGE_CHUNK_LEN);
        let chunks: Vec<_> = split(1, &data).unwrap().collect();
        let mut r = Reassembler::new(1 << 20, 1000, 4);
        assert_eq!(r.accept(&chunks[0], 0), Ok(None));
        let mut liar = chunks[1].clone();
        liar.total_len += 1;
        assert!(r.accept(&liar, 0).is_err());
        let mut changed = chunks[0].clone();
        changed.data[0] ^= 1;
        assert_eq!(r.accept(&changed, 0), Err(ChunkError::Conflicting));
        assert_eq!(r.accept(&chunks[1], 0), Ok(Some(data)));
        assert_eq!(r.stats().rejected_chunks, 2);
    }

    #[test]
    fn refuses_a_well_formed_chunk_that_disagrees_with_the_image_s_layout() {
        let data = image(2 * IMAGE_CHUNK_LEN);
        let chunks: Vec<_> = split(1, &data).unwrap().collect();
        let mut r = Reassembler::new(1 << 20, 1000, 4);
        assert_eq!(r.accept(&chunks[0], 0), Ok(None));
        // Each passes `check_chunk` on its own; only the image's first chunk says
        // they cannot belong to it.
        let shorter = split(1, &data[..IMAGE_CHUNK_LEN + 1])
            .unwrap()
            .nth(1)
            .unwrap();
        assert_eq!(check_chunk(&shorter), Ok(()));
        assert_eq!(r.accept(&shorter, 0), Err(ChunkError::Inconsistent));
        let longer = split(1, &image(3 * IMAGE_CHUNK_LEN))
            .unwrap()
            .nth(2)
            .unwrap();
        assert_eq!(check_chunk(&longer), Ok(()));
        assert_eq!(r.accept(&longer, 0), Err(ChunkError::Inconsistent));
        assert_eq!(r.stats().rejected_chunks, 2);
        assert_eq!(r.accept(&chunks[1], 0), Ok(Some(data)));
    }

    #[test]
    fn forgets_an_incomplete_image_after_the_timeout() {
        let data = image(2 * IMAGE_CHUNK_LEN);
        let chunks: Vec<_> = split(1, &data).unwrap().collect();
        let mut r = Reassembler::new(1 << 20, 500, 4);
        r.accept(&chunks[0], 100).unwrap();
        assert_eq!(r.expire(599), 0);
        assert_eq!(r.expire(600), 1);
        assert_eq!(r.stats().timed_out, 1);
        // The late chunk starts a new, incomplete image rather than completing the old one.
        assert_eq!(r.accept(&chunks[1], 700), Ok(None));
        assert_eq!(r.in_flight(), 1);
    }

    #[test]
    fn refuses_images_over_the_limit_and_bounds_images_in_flight() {
        let data = image(2 * IMAGE_CHUNK_LEN);
        let mut r = Reassembler::new(IMAGE_CHUNK_LEN, 1000, 2);
        let first = split(1, &data).unwrap().next().unwrap();
        assert_eq!(r.accept(&first, 0), Err(ChunkError::TooLarge));
        let mut r = Reassembler::new(1 << 20, 1000, 2);
        for id in 0..3 {
            let c = split(id, &data).unwrap().next().unwrap();
            r.accept(&c, u64::from(id)).unwrap();
        }
        assert_eq!(r.in_flight(), 2);
        assert_eq!(r.stats().evicted, 1);
    }
}
