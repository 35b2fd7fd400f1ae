//! The picture a simulated rover sends with an approval task: a small binary PPM (the
//! format the rover's cameras write, see hal-sim's camera) of sky, ground and a rock
//! whose place and shade follow the task number, so two tasks' pictures differ and an
//! astronaut has something to judge. Small (about 1.2 kB), so a serial radio carries
//! it in a fraction of a second.

/// Picture width, pixels.
pub const WIDTH: usize = 24;
/// Picture height, pixels.
pub const HEIGHT: usize = 16;

/// The PPM (P6) bytes of task `task`'s picture.
pub fn picture(task: u32) -> Vec<u8> {
    let mut out = format!("P6\n{WIDTH} {HEIGHT}\n255\n").into_bytes();
    let horizon = HEIGHT * 2 / 5;
    let cx = 6 + (task as usize * 5) % (WIDTH - 12);
    let cy = horizon + 5;
    let shade = 90 + (task * 37 % 100) as u8;
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (dx, dy) = (x as f64 - cx as f64, (y as f64 - cy as f64) * 1.6);
            let r = dx.hypot(dy);
            let px = if r < 4.0 {
                // Lit from the upper left.
                let lit = (((-dx - dy) / 4.0) * 25.0) as i32;
                let v = |c: u8| (i32::from(c) + lit).clamp(0, 255) as u8;
                [v(shade), v(shade - 10), v(shade - 25)]
            } else if y < horizon {
                // A pale sky, darker towards the top.
                let k = (y * 60 / horizon) as u8;
                [170 + k / 2, 130 + k / 2, 110 + k / 3]
            } else {
                // Ochre ground with a little texture.
                let grain = ((x * 7 + y * 13) % 5) as u8 * 4;
                [150 + grain, 90 + grain / 2, 50]
            };
            out.extend_from_slice(&px);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_is_a_whole_ppm_and_differs_between_tasks() {
        let a = picture(1);
        let header = format!("P6\n{WIDTH} {HEIGHT}\n255\n");
        assert!(a.starts_with(header.as_bytes()));
        assert_eq!(a.len(), header.len() + WIDTH * HEIGHT * 3);
        assert_ne!(a, picture(2));
        assert!(
            protocol::image::split(1, &a).is_ok(),
            "fits the link's image chunks"
        );
    }
}
