//! A frame's labels: the image cut into square cells, each labelled obstacle (1)
//! when most of its pixels show an object, from the renderer's own object mask.

use serde::Serialize;

use crate::world::camera::ObjectMask;

/// The labels of one frame, as written to `frame_NNNN.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CellLabels {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Side of a cell, pixels; divides the width and the height.
    pub cell_px: u32,
    /// Cells across: `width / cell_px`.
    pub cols: u32,
    /// Cells down: `height / cell_px`.
    pub rows: u32,
    /// One label per cell, row-major from the top left: 1 when more than half of
    /// the cell's pixels show an object, else 0.
    pub labels: Vec<u8>,
}

impl CellLabels {
    /// The label of the cell in column `col`, row `row`.
    pub fn at(&self, col: u32, row: u32) -> u8 {
        self.labels[(row * self.cols + col) as usize]
    }
}

/// Labels `mask` in cells of `cell_px` pixels, which must divide its width and
/// height (checked by the caller; a remainder would be left unlabelled).
pub fn cell_labels(mask: &ObjectMask, cell_px: u32) -> CellLabels {
    let cell = cell_px.max(1);
    let (cols, rows) = (mask.width / cell, mask.height / cell);
    let mut covered = vec![0u32; (cols * rows) as usize];
    for y in 0..rows * cell {
        let row = &mask.ids[(y * mask.width) as usize..][..(cols * cell) as usize];
        let line = &mut covered[((y / cell) * cols) as usize..][..cols as usize];
        for (x, id) in row.iter().enumerate() {
            if *id != 0 {
                line[x / cell as usize] += 1;
            }
        }
    }
    // "Most of its pixels": strictly more than half.
    let half = cell * cell / 2;
    CellLabels {
        width: mask.width,
        height: mask.height,
        cell_px: cell,
        cols,
        rows,
        labels: covered.into_iter().map(|n| u8::from(n > half)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_is_an_obstacle_only_when_more_than_half_of_its_pixels_show_an_object() {
        // 3 x 2 cells of 4 px: cell (0, 0) gets 8 of 16 object pixels, cell (1, 0)
        // gets 9, cell (2, 1) all 16, the rest none.
        let (w, h) = (12, 8);
        let mut ids = vec![0u16; w * h];
        for y in 0..4 {
            for x in 0..2 {
                ids[y * w + x] = 1;
            }
            for x in 4..6 {
                ids[y * w + x] = 2;
            }
        }
        ids[6] = 2;
        for y in 4..8 {
            for x in 8..12 {
                ids[y * w + x] = 3;
            }
        }
        let mask = ObjectMask {
            width: w as u32,
            height: h as u32,
            ids,
        };
        let labels = cell_labels(&mask, 4);
        assert_eq!((labels.cols, labels.rows), (3, 2));
        assert_eq!(labels.labels, [0, 1, 0, 0, 0, 1]);
        assert_eq!(
            (labels.at(1, 0), labels.at(2, 1), labels.at(0, 0)),
            (1, 1, 0)
        );
    }

    #[test]
    fn the_labels_serialise_in_the_documented_order() {
        let mask = ObjectMask {
            width: 2,
            height: 2,
            ids: vec![1, 1, 0, 1],
        };
        let json = serde_json::to_string(&cell_labels(&mask, 1)).expect("json");
        assert_eq!(
            json,
            r#"{"width":2,"height":2,"cell_px":1,"cols":2,"rows":2,"labels":[1,1,0,1]}"#
        );
    }
}
