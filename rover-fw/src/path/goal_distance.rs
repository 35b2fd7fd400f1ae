//! A heuristic that knows about walls: the distance to the goal over a coarse grid
//! of blocks (beyond the thesis, which uses the straight-line distance alone).
//!
//! The straight-line heuristic of thesis 6.3.5 is blind to walls, so in a cluttered
//! room A* expands every node nearer than the detour. When a search runs long, this
//! field is computed once: Dijkstra from the goal's block over 8-connected blocks of
//! `BLOCK_CELLS` x `BLOCK_CELLS` cells, a block being open when any of its cells is
//! passable. Any two points closer than a block side lie in the same or adjacent
//! blocks, so every passable path is a walk over open blocks: where the field says
//! the goal cannot be reached, it cannot. The field, divided by the octile excess
//! (an 8-connected walk is at most 8.24 % longer than the straight line it follows)
//! and less two block diagonals, estimates the remaining distance from below; the
//! search takes the larger of it and the straight-line distance. The estimate can
//! exceed the truth only for paths that squeeze diagonally through block corners,
//! which costs at most path quality, never correctness: every path is still checked.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::nav::Point;

use super::plan_grid::{CellClass, PlanGrid};

/// Cells on a block side.
const BLOCK_CELLS: usize = 4;

/// Largest ratio of the octile to the straight-line distance, sqrt(4 - 2 sqrt(2)).
const OCTILE_EXCESS: f64 = 1.082_392_200_292_394;

/// Distances to the goal over blocks.
pub struct GoalDistance {
    width: usize,
    height: usize,
    block_m: f64,
    origin: Point,
    /// Metres along the block walk, `f64::INFINITY` where the goal cannot be reached.
    field: Vec<f64>,
}

impl GoalDistance {
    /// The field of `grid` towards `goal` (unknown cells open when `unknown_ok`).
    pub fn new(grid: &PlanGrid, goal: Point, unknown_ok: bool) -> Self {
        let width = grid.width().div_ceil(BLOCK_CELLS);
        let height = grid.height().div_ceil(BLOCK_CELLS);
        let mut open = vec![false; width * height];
        for y in 0..grid.height() {
            for x in 0..grid.width() {
                let passable = match grid.class(x, y) {
                    Some(CellClass::Free) => true,
                    Some(CellClass::Unknown) => unknown_ok,
                    _ => false,
                };
                if passable {
                    open[(y / BLOCK_CELLS) * width + x / BLOCK_CELLS] = true;
                }
            }
        }
        let block_m = BLOCK_CELLS as f64 * grid.resolution_m();
        let mut field = vec![f64::INFINITY; width * height];
        let mut this = Self {
            width,
            height,
            block_m,
            origin: grid.origin(),
            field: Vec::new(),
        };
        if let Some(g) = this.block_of(goal) {
            dijkstra(&open, width, height, block_m, g, &mut field);
        }
        this.field = field;
        this
    }

    fn block_of(&self, p: Point) -> Option<usize> {
        let fx = (p.x - self.origin.x) / self.block_m;
        let fy = (p.y - self.origin.y) / self.block_m;
        let inside = fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64;
        inside.then(|| fy as usize * self.width + fx as usize)
    }

    /// A lower bound on the length of any passable path from `p` to the goal,
    /// metres; infinite when the blocks show none exists.
    pub fn lower_bound(&self, p: Point) -> f64 {
        let Some(b) = self.block_of(p) else {
            return f64::INFINITY;
        };
        let d = self.field[b];
        if d.is_infinite() {
            return d;
        }
        (d / OCTILE_EXCESS - 2.0 * std::f64::consts::SQRT_2 * self.block_m).max(0.0)
    }
}

/// Dijkstra over the open blocks from block `goal`.
fn dijkstra(
    open: &[bool],
    width: usize,
    height: usize,
    block_m: f64,
    goal: usize,
    field: &mut [f64],
) {
    let mut heap = BinaryHeap::new();
    field[goal] = 0.0;
    heap.push(Reverse((0u64, goal)));
    let diagonal = std::f64::consts::SQRT_2 * block_m;
    while let Some(Reverse((bits, b))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > field[b] {
            continue;
        }
        let (x, y) = ((b % width) as i64, (b / width) as i64);
        for (dx, dy) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                continue;
            }
            let n = ny as usize * width + nx as usize;
            if !open[n] {
                continue;
            }
            let nd = d + if dx != 0 && dy != 0 {
                diagonal
            } else {
                block_m
            };
            if nd < field[n] {
                field[n] = nd;
                heap.push(Reverse((nd.to_bits(), n)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::plan_grid::Occupancy;

    #[test]
    fn the_bound_sees_the_wall_and_stays_below_the_way_round() {
        // 4 m x 2 m, a wall at x = 2 m from y = 0 up to 1.6 m: from (1, 0.5) to
        // (3, 0.5) the way round is over 3 m, the straight line 2 m.
        let (w, h) = (80, 40);
        let mut occ = vec![Occupancy::Free; w * h];
        for y in 0..32 {
            occ[y * w + 40] = Occupancy::Obstacle;
        }
        let grid = PlanGrid::from_occupancy(w, h, 0.05, Point::new(0.0, 0.0), &occ, 4).unwrap();
        let field = GoalDistance::new(&grid, Point::new(3.0, 0.5), true);
        let bound = field.lower_bound(Point::new(1.0, 0.5));
        // Over the top of the margin (y >= 1.8): at least 2 x sqrt(1^2 + 1.3^2) = 3.28.
        assert!(bound > 2.2 && bound < 3.28, "{bound}");
        assert!(field.lower_bound(Point::new(3.0, 0.5)) == 0.0);
        let closed = {
            let mut occ = occ.clone();
            for y in 32..40 {
                occ[y * w + 40] = Occupancy::Obstacle;
            }
            PlanGrid::from_occupancy(w, h, 0.05, Point::new(0.0, 0.0), &occ, 4).unwrap()
        };
        let none = GoalDistance::new(&closed, Point::new(3.0, 0.5), true);
        assert!(none.lower_bound(Point::new(1.0, 0.5)).is_infinite());
        assert!(none.lower_bound(Point::new(-1.0, 0.5)).is_infinite());
    }
}
