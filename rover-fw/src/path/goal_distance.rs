//! A heuristic that knows about walls: the distance to the goal over a coarse grid
//! of blocks (beyond the thesis, which uses the straight-line distance alone).
//!
//! The straight-line heuristic of thesis 6.3.5 is blind to walls, so in a cluttered
//! room A* expands every node nearer than the detour. When a search runs long, this
//! field is computed once: a shortest-walk search from the goal's block over
//! 8-connected blocks of `BLOCK_CELLS` x `BLOCK_CELLS` cells, a block being open when
//! any of its cells is passable. Any two points closer than a block side lie in the
//! same or adjacent blocks, so every passable path is a walk over open blocks: where
//! the field says the goal cannot be reached, it cannot. The field, divided by the
//! octile excess (an 8-connected walk is at most 8.24 % longer than the straight line
//! it follows) and less two block diagonals, estimates the remaining distance from
//! below; the search takes the larger of it and the straight-line distance. The
//! estimate can exceed the truth only for paths that squeeze diagonally through block
//! corners, which costs at most path quality, never correctness: every path is still
//! checked.
//!
//! The walk is priced in whole fifths of a block side, 5 straight and 7 diagonal
//! (7/5 is under sqrt 2, so the price never exceeds the octile length and the bound
//! stays below), which lets a bucket queue of 8 rotating buckets replace a binary
//! heap: each block is settled once, in order, without comparisons.

use crate::nav::Point;

use super::plan_grid::{CellClass, PlanGrid};

/// Cells on a block side.
const BLOCK_CELLS: usize = 4;

/// Largest ratio of the octile to the straight-line distance, sqrt(4 - 2 sqrt(2)).
const OCTILE_EXCESS: f64 = 1.082_392_200_292_394;

/// Price of a straight step between blocks, in fifths of a block side.
const STRAIGHT: u32 = 5;

/// Price of a diagonal step (under 5 sqrt 2, so never above the octile length).
const DIAGONAL: u32 = 7;

/// Buckets of the rotating queue: more than the dearest step.
const BUCKETS: usize = 8;

/// Not reached.
const UNREACHED: u32 = u32::MAX;

/// Distances to the goal over blocks.
pub struct GoalDistance {
    width: usize,
    height: usize,
    block_m: f64,
    origin: Point,
    /// Price of the cheapest block walk to the goal, fifths of a block side;
    /// `UNREACHED` where the goal cannot be reached.
    field: Vec<u32>,
}

impl GoalDistance {
    /// The field of `grid` towards `goal` (unknown cells open when `unknown_ok`).
    pub fn new(grid: &PlanGrid, goal: Point, unknown_ok: bool) -> Self {
        let width = grid.width().div_ceil(BLOCK_CELLS);
        let height = grid.height().div_ceil(BLOCK_CELLS);
        let open = open_blocks(grid, width, height, unknown_ok);
        let mut this = Self {
            width,
            height,
            block_m: BLOCK_CELLS as f64 * grid.resolution_m(),
            origin: grid.origin(),
            field: vec![UNREACHED; width * height],
        };
        if let Some(g) = this.block_of(goal) {
            walk_prices(&open, width, height, g, &mut this.field);
        }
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
        let price = self.field[b];
        if price == UNREACHED {
            return f64::INFINITY;
        }
        let d = f64::from(price) / f64::from(STRAIGHT) * self.block_m;
        (d / OCTILE_EXCESS - 2.0 * std::f64::consts::SQRT_2 * self.block_m).max(0.0)
    }
}

/// Per block, whether any of its cells is passable.
fn open_blocks(grid: &PlanGrid, width: usize, height: usize, unknown_ok: bool) -> Vec<bool> {
    let passable = |c: &CellClass| match c {
        CellClass::Free => true,
        CellClass::Unknown => unknown_ok,
        _ => false,
    };
    let mut open = vec![false; width * height];
    for y in 0..grid.height() {
        let row = &mut open[(y / BLOCK_CELLS) * width..][..width];
        for (slot, cells) in row.iter_mut().zip(grid.row_classes(y).chunks(BLOCK_CELLS)) {
            *slot = *slot || cells.iter().any(passable);
        }
    }
    open
}

/// Cheapest walk prices over the open blocks from block `goal` (Dial's algorithm:
/// the queue is `BUCKETS` lists, bucket `d % BUCKETS` holding the blocks at price d).
fn walk_prices(open: &[bool], width: usize, height: usize, goal: usize, field: &mut [u32]) {
    const STEPS: [(i64, i64, u32); 8] = [
        (1, 0, STRAIGHT),
        (-1, 0, STRAIGHT),
        (0, 1, STRAIGHT),
        (0, -1, STRAIGHT),
        (1, 1, DIAGONAL),
        (1, -1, DIAGONAL),
        (-1, 1, DIAGONAL),
        (-1, -1, DIAGONAL),
    ];
    let mut buckets: [Vec<u32>; BUCKETS] = Default::default();
    field[goal] = 0;
    buckets[0].push(goal as u32);
    let mut waiting = 1usize;
    let mut d = 0u32;
    let mut current = Vec::new();
    while waiting > 0 {
        std::mem::swap(&mut current, &mut buckets[d as usize % BUCKETS]);
        waiting -= current.len();
        for &b in &current {
            let b = b as usize;
            if field[b] != d {
                continue; // reached more cheaply since it was queued
            }
            let (x, y) = ((b % width) as i64, (b / width) as i64);
            for (dx, dy, price) in STEPS {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                    continue;
                }
                let n = ny as usize * width + nx as usize;
                let nd = d + price;
                if open[n] && nd < field[n] {
                    field[n] = nd;
                    buckets[nd as usize % BUCKETS].push(n as u32);
                    waiting += 1;
                }
            }
        }
        current.clear();
        d += 1;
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
