//! The image in 16x16 tiles over rayon: the one parallel loop every mode's
//! per-pixel work goes through. Results land in scanline order and ray counts
//! are summed, so the image does not depend on how tiles were scheduled.

use rayon::prelude::*;

use super::RayCounts;

/// Tile side in pixels (section 7).
pub const TILE: usize = 16;

/// Runs `pixel(x, y, rays)` for every pixel of a `width x height` image,
/// tile by tile in parallel; returns the results in scanline order and the
/// summed ray counts.
pub fn map_pixels<T: Send + Clone + Default>(
    width: usize,
    height: usize,
    pixel: impl Fn(usize, usize, &mut RayCounts) -> T + Sync,
) -> (Vec<T>, RayCounts) {
    map_pixel_runs(width, height, 1, |xs, y, rays, out| {
        out.extend(xs.map(|x| pixel(x, y, rays)))
    })
}

/// Runs `run(xs, y, rays, out)` over runs `xs` of at most `length`
/// consecutive pixels of a tile's row (work that fills its lanes from
/// several pixels), tile by tile in parallel; `run` pushes one result per
/// pixel of `xs`, in order, onto `out`. Returns the results in scanline
/// order and the summed ray counts.
pub fn map_pixel_runs<T: Send + Clone + Default>(
    width: usize,
    height: usize,
    length: usize,
    run: impl Fn(std::ops::Range<usize>, usize, &mut RayCounts, &mut Vec<T>) + Sync,
) -> (Vec<T>, RayCounts) {
    let length = length.max(1);
    let tiles_x = width.div_ceil(TILE);
    let tiles: Vec<(usize, usize)> = (0..height.div_ceil(TILE))
        .flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty)))
        .collect();
    let results: Vec<(usize, usize, Vec<T>, RayCounts)> = tiles
        .par_iter()
        .map(|&(tx, ty)| {
            let mut rays = RayCounts::default();
            let (x0, x1) = (tx * TILE, ((tx + 1) * TILE).min(width));
            let (y0, y1) = (ty * TILE, ((ty + 1) * TILE).min(height));
            let mut out = Vec::with_capacity((x1 - x0) * (y1 - y0));
            for y in y0..y1 {
                for start in (x0..x1).step_by(length) {
                    run(start..(start + length).min(x1), y, &mut rays, &mut out);
                }
            }
            assert_eq!(out.len(), (x1 - x0) * (y1 - y0), "one result per pixel");
            (tx, ty, out, rays)
        })
        .collect();
    let mut pixels = vec![T::default(); width * height];
    let mut rays = RayCounts::default();
    for (tx, ty, out, r) in results {
        rays.add(&r);
        let (x0, x1) = (tx * TILE, ((tx + 1) * TILE).min(width));
        for (k, p) in out.into_iter().enumerate() {
            let (x, y) = (x0 + k % (x1 - x0), ty * TILE + k / (x1 - x0));
            pixels[y * width + x] = p;
        }
    }
    (pixels, rays)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pixel_once_in_scanline_order() {
        let (w, h) = (37, 21);
        let (px, rays) = map_pixels(w, h, |x, y, r| {
            r.camera += 1;
            y * w + x
        });
        assert_eq!(px, (0..w * h).collect::<Vec<_>>());
        assert_eq!(rays.camera, (w * h) as u64);
    }

    #[test]
    fn runs_cover_each_row_of_a_tile_once() {
        let (w, h) = (37, 21);
        for length in [1, 3, 16, 40] {
            let (px, rays) = map_pixel_runs(w, h, length, |xs, y, r, out| {
                assert!(xs.len() <= length && !xs.is_empty());
                r.camera += 1;
                out.extend(xs.map(|x| y * w + x));
            });
            assert_eq!(px, (0..w * h).collect::<Vec<_>>());
            let runs_per_row: usize = [16, 16, 5].iter().map(|t: &usize| t.div_ceil(length)).sum();
            assert_eq!(rays.camera, (runs_per_row * h) as u64);
        }
    }
}
