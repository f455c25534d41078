//! A piecewise-constant image target, held as compactly as its values allow.
//!
//! An 8-bit grey image has at most 256 distinct values and a 16-bit one 65 536: such an
//! image is held as one index per pixel into a table of its levels (the decoded bytes
//! themselves, for 8- and 16-bit grey), not as one `f64` per pixel. The values read back
//! are exactly those of the conversion of the module docs of [`crate::target`]; only
//! images with more distinct values than a 16-bit index holds (colour photographs, float
//! arrays) are held as `f64`.

use crate::error::{invalid, Result};

/// How the values are stored.
#[derive(Clone, Debug)]
enum Store {
    /// `levels[index[i]]`, at most 256 levels.
    Levels8 { levels: Vec<f64>, index: Vec<u8> },
    /// `levels[index[i]]`, at most 65 536 levels.
    Levels16 { levels: Vec<f64>, index: Vec<u16> },
    /// One value per pixel.
    Values(Vec<f64>),
}

/// A `width` x `height` image of finite values, row-major with the top row (largest
/// $y$) first. Built only through validated constructors: its size always matches its
/// values.
#[derive(Clone, Debug)]
pub struct PixelImage {
    width: usize,
    height: usize,
    store: Store,
}

impl PartialEq for PixelImage {
    /// Equal sizes and equal values, however they are stored.
    fn eq(&self, other: &PixelImage) -> bool {
        self.width == other.width
            && self.height == other.height
            && (0..self.len()).all(|i| self.value(i) == other.value(i))
    }
}

fn check_size(width: usize, height: usize, len: usize) -> Result<()> {
    if width == 0 || height == 0 || width.checked_mul(height) != Some(len) {
        return Err(invalid(format!(
            "target image must be non-empty with width*height values (got {width} x {height}, {len} values)"
        )));
    }
    Ok(())
}

fn check_finite(levels: &[f64]) -> Result<()> {
    if levels.iter().any(|v| !v.is_finite()) {
        return Err(invalid("target image has non-finite pixel values"));
    }
    Ok(())
}

/// The size matches the index, the levels are finite and every index has its level.
fn check_levels<K: Copy + Into<usize>>(
    width: usize,
    height: usize,
    levels: &[f64],
    index: &[K],
) -> Result<()> {
    check_size(width, height, index.len())?;
    check_finite(levels)?;
    // an index type no wider than the levels cannot point past them: no scan
    let cap = 1usize << (8 * std::mem::size_of::<K>());
    if levels.len() < cap && index.iter().any(|&k| k.into() >= levels.len()) {
        return Err(invalid("an image's level index points past its levels"));
    }
    Ok(())
}

impl PixelImage {
    /// An image of the given values (row-major, top row first); refuses a size that does
    /// not match or a non-finite value.
    pub fn new(width: usize, height: usize, values: Vec<f64>) -> Result<PixelImage> {
        check_size(width, height, values.len())?;
        check_finite(&values)?;
        Ok(PixelImage {
            width,
            height,
            store: Store::Values(values),
        })
    }

    /// An image whose pixel `i` is `levels[index[i]]` (at most 256 levels).
    pub(crate) fn from_levels8(
        width: usize,
        height: usize,
        levels: Vec<f64>,
        index: Vec<u8>,
    ) -> Result<PixelImage> {
        check_levels(width, height, &levels, &index)?;
        Ok(PixelImage {
            width,
            height,
            store: Store::Levels8 { levels, index },
        })
    }

    /// An image whose pixel `i` is `levels[index[i]]` (at most 65 536 levels).
    pub(crate) fn from_levels16(
        width: usize,
        height: usize,
        levels: Vec<f64>,
        index: Vec<u16>,
    ) -> Result<PixelImage> {
        check_levels(width, height, &levels, &index)?;
        Ok(PixelImage {
            width,
            height,
            store: Store::Levels16 { levels, index },
        })
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Pixels.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Never: an image has at least one pixel.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The value of pixel `i` (row-major, top row first); `i` must be below
    /// [`len`](Self::len).
    #[inline]
    pub fn value(&self, i: usize) -> f64 {
        match &self.store {
            Store::Levels8 { levels, index } => levels[usize::from(index[i])],
            Store::Levels16 { levels, index } => levels[usize::from(index[i])],
            Store::Values(v) => v[i],
        }
    }

    /// Writes row `r` (from the top) into `out` (`width` values).
    pub fn row_into(&self, r: usize, out: &mut [f64]) {
        let w = self.width;
        let span = r * w..(r + 1) * w;
        match &self.store {
            Store::Levels8 { levels, index } => {
                for (o, &k) in out.iter_mut().zip(&index[span]) {
                    *o = levels[usize::from(k)];
                }
            }
            Store::Levels16 { levels, index } => {
                for (o, &k) in out.iter_mut().zip(&index[span]) {
                    *o = levels[usize::from(k)];
                }
            }
            Store::Values(v) => out[..w].copy_from_slice(&v[span]),
        }
    }

    /// All values as one vector (a copy: `8 * len()` bytes).
    pub fn values(&self) -> Vec<f64> {
        match &self.store {
            Store::Values(v) => v.clone(),
            _ => (0..self.len()).map(|i| self.value(i)).collect(),
        }
    }

    /// The values in order, without a copy.
    pub fn iter(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.len()).map(move |i| self.value(i))
    }

    /// $\sum_i v_i^2$: by level counts when the image is held by levels.
    pub fn sum_sq(&self) -> f64 {
        fn by_levels<K: Copy + Into<usize>>(levels: &[f64], index: &[K]) -> f64 {
            // the constructors keep every index below levels.len()
            let mut count = vec![0u64; levels.len()];
            for &k in index {
                count[k.into()] += 1;
            }
            levels
                .iter()
                .zip(&count)
                .map(|(v, &c)| c as f64 * v * v)
                .sum()
        }
        match &self.store {
            Store::Levels8 { levels, index } => by_levels(levels, index),
            Store::Levels16 { levels, index } => by_levels(levels, index),
            Store::Values(v) => v.iter().map(|v| v * v).sum(),
        }
    }

    /// Bytes the pixels occupy.
    pub fn bytes(&self) -> usize {
        match &self.store {
            Store::Levels8 { levels, index } => 8 * levels.len() + index.len(),
            Store::Levels16 { levels, index } => 8 * levels.len() + 2 * index.len(),
            Store::Values(v) => 8 * v.len(),
        }
    }

    /// The image moved by whole pixels, `right` along x and `up` along y; what leaves is
    /// lost and what enters is 0. Held by levels as the original is when a level 0 is
    /// there or can be added.
    #[must_use]
    pub fn shifted(&self, right: i64, up: i64) -> PixelImage {
        fn shift<T: Copy>(src: &[T], w: usize, h: usize, right: i64, up: i64, fill: T) -> Vec<T> {
            let mut out = vec![fill; src.len()];
            let (wi, hi) = (w as i64, h as i64);
            for r in 0..hi {
                // rows run from the top: moving up lowers the row index
                let src_r = r + up;
                if !(0..hi).contains(&src_r) {
                    continue;
                }
                // columns c with 0 <= c - right < w
                let c0 = right.clamp(0, wi);
                let c1 = (wi + right).clamp(0, wi);
                for c in c0..c1 {
                    out[(r * wi + c) as usize] = src[(src_r * wi + c - right) as usize];
                }
            }
            out
        }
        fn zero_level(levels: &[f64], cap: usize) -> Option<(Vec<f64>, usize)> {
            if let Some(k) = levels.iter().position(|v| *v == 0.0) {
                return Some((levels.to_vec(), k));
            }
            (levels.len() < cap).then(|| {
                let mut l = levels.to_vec();
                l.push(0.0);
                (l, levels.len())
            })
        }
        let (w, h) = (self.width, self.height);
        let store = match &self.store {
            Store::Levels8 { levels, index } => {
                if let Some((levels, z)) = zero_level(levels, 256) {
                    Store::Levels8 {
                        levels,
                        index: shift(index, w, h, right, up, z as u8),
                    }
                } else {
                    // all 256 levels taken and none is 0: widen the index
                    let wide: Vec<u16> = index.iter().map(|&k| u16::from(k)).collect();
                    let mut levels = levels.clone();
                    levels.push(0.0);
                    Store::Levels16 {
                        index: shift(&wide, w, h, right, up, 256),
                        levels,
                    }
                }
            }
            Store::Levels16 { levels, index } => match zero_level(levels, 65_536) {
                Some((levels, z)) => Store::Levels16 {
                    levels,
                    index: shift(index, w, h, right, up, z as u16),
                },
                None => Store::Values(shift(&self.values(), w, h, right, up, 0.0)),
            },
            Store::Values(v) => Store::Values(shift(v, w, h, right, up, 0.0)),
        };
        PixelImage {
            width: w,
            height: h,
            store,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(w: usize, h: usize) -> Vec<f64> {
        (0..w * h).map(|i| ((i * 37) % 5) as f64 * 0.25).collect()
    }

    /// The same values held three ways.
    fn three_ways(w: usize, h: usize) -> [PixelImage; 3] {
        let v = sample(w, h);
        let levels: Vec<f64> = vec![0.0, 0.25, 0.5, 0.75, 1.0];
        let index: Vec<usize> = v.iter().map(|x| (x * 4.0).round() as usize).collect();
        [
            PixelImage::new(w, h, v.clone()).unwrap(),
            PixelImage::from_levels8(
                w,
                h,
                levels.clone(),
                index.iter().map(|&k| k as u8).collect(),
            )
            .unwrap(),
            PixelImage::from_levels16(w, h, levels, index.iter().map(|&k| k as u16).collect())
                .unwrap(),
        ]
    }

    #[test]
    fn every_store_reads_back_the_same_values() {
        let (w, h) = (7, 5);
        let v = sample(w, h);
        for img in three_ways(w, h) {
            assert_eq!(img.values(), v);
            assert_eq!(img.iter().collect::<Vec<_>>(), v);
            let mut row = vec![0.0; w];
            for r in 0..h {
                img.row_into(r, &mut row);
                assert_eq!(row, v[r * w..(r + 1) * w]);
            }
            let direct: f64 = v.iter().map(|x| x * x).sum();
            assert!((img.sum_sq() - direct).abs() <= 1e-14 * direct);
        }
        let [a, b, c] = three_ways(w, h);
        assert_eq!(a, b);
        assert_eq!(b, c);
        // one byte per pixel and the levels, against eight per pixel
        let [a, b, _] = three_ways(40, 30);
        assert_eq!(b.bytes(), 1200 + 8 * 5);
        assert_eq!(a.bytes(), 8 * 1200);
    }

    #[test]
    fn shifts_agree_across_stores_and_fill_with_zero() {
        let (w, h) = (6, 4);
        let v = sample(w, h);
        for (right, up) in [(0, 0), (2, 1), (-3, 2), (1, -1), (9, 0), (0, -7)] {
            let mut want = vec![0.0; w * h];
            for r in 0..h as i64 {
                for c in 0..w as i64 {
                    let (sr, sc) = (r + up, c - right);
                    if (0..h as i64).contains(&sr) && (0..w as i64).contains(&sc) {
                        want[(r * w as i64 + c) as usize] = v[(sr * w as i64 + sc) as usize];
                    }
                }
            }
            for img in three_ways(w, h) {
                assert_eq!(img.shifted(right, up).values(), want, "({right},{up})");
            }
        }
        // 256 levels, none of them 0: the index widens and 0 enters
        let levels: Vec<f64> = (0..256).map(|k| 1.0 + k as f64).collect();
        let img = PixelImage::from_levels8(2, 1, levels, vec![3, 255]).unwrap();
        assert_eq!(img.shifted(1, 0).values(), vec![0.0, 4.0]);
    }

    #[test]
    fn bad_sizes_indices_and_values_are_refused() {
        assert!(PixelImage::new(3, 3, vec![1.0; 4]).is_err());
        assert!(PixelImage::new(0, 3, vec![]).is_err());
        assert!(PixelImage::new(1, 1, vec![f64::NAN]).is_err());
        assert!(PixelImage::from_levels8(2, 1, vec![0.0], vec![0, 1]).is_err());
        assert!(PixelImage::from_levels16(1, 1, vec![f64::INFINITY], vec![0]).is_err());
    }
}
