//! Owned images and borrowed views.
//!
//! [`Image<T>`] owns a row-major buffer without padding; [`ImageView`] borrows
//! a rectangle of one with a stride, so a crop costs nothing.

use std::fmt;

/// An error building an image from caller data.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The buffer length does not match `width * height`.
    #[error("image buffer holds {got} samples, {width}x{height} needs {want}")]
    BufferSize {
        /// Samples supplied.
        got: usize,
        /// Samples needed.
        want: usize,
        /// Width asked for.
        width: usize,
        /// Height asked for.
        height: usize,
    },
    /// A crop rectangle reaches outside the image.
    #[error("crop {x},{y} {w}x{h} lies outside the {width}x{height} image")]
    Crop {
        /// Left column of the crop.
        x: usize,
        /// Top row of the crop.
        y: usize,
        /// Crop width.
        w: usize,
        /// Crop height.
        h: usize,
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
    },
}

/// An owned, row-major image of `T` samples (one channel).
#[derive(Clone, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

impl<T> fmt::Debug for Image<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Image<{}>({}x{})", std::any::type_name::<T>(), self.width, self.height)
    }
}

impl<T: Clone> Image<T> {
    /// An image of `width` × `height` samples, every one `fill`.
    #[must_use]
    pub fn new(width: usize, height: usize, fill: T) -> Self {
        Self { width, height, data: vec![fill; width * height] }
    }
}

impl<T> Image<T> {
    /// Wraps a row-major buffer; its length must be `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Result<Self, ImageError> {
        if data.len() != width * height {
            return Err(ImageError::BufferSize { got: data.len(), want: width * height, width, height });
        }
        Ok(Self { width, height, data })
    }

    /// Builds an image by calling `f(x, y)` for every pixel.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self { width, height, data }
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// `(width, height)`.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Number of pixels.
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True for a zero-sized image.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// All samples, row-major.
    #[must_use]
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// All samples, row-major, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// The buffer, consuming the image.
    #[must_use]
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// Row `y`. Panics if `y >= height` (a bug in the caller's loop, not data).
    #[must_use]
    pub fn row(&self, y: usize) -> &[T] {
        &self.data[y * self.width..(y + 1) * self.width]
    }

    /// Row `y`, mutable.
    pub fn row_mut(&mut self, y: usize) -> &mut [T] {
        &mut self.data[y * self.width..(y + 1) * self.width]
    }

    /// The sample at `(x, y)`, or `None` outside the image.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<&T> {
        if x < self.width && y < self.height {
            self.data.get(y * self.width + x)
        } else {
            None
        }
    }

    /// Mutable sample at `(x, y)`, or `None` outside the image.
    pub fn get_mut(&mut self, x: usize, y: usize) -> Option<&mut T> {
        if x < self.width && y < self.height {
            self.data.get_mut(y * self.width + x)
        } else {
            None
        }
    }

    /// A view of the whole image.
    #[must_use]
    pub fn view(&self) -> ImageView<'_, T> {
        ImageView { data: &self.data, width: self.width, height: self.height, stride: self.width }
    }

    /// A view of the rectangle at `(x, y)` of size `w` × `h`.
    pub fn crop(&self, x: usize, y: usize, w: usize, h: usize) -> Result<ImageView<'_, T>, ImageError> {
        self.view().crop(x, y, w, h)
    }

    /// A new image with `f` applied to every sample.
    #[must_use]
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Image<U> {
        Image { width: self.width, height: self.height, data: self.data.iter().map(f).collect() }
    }
}

impl<T> std::ops::Index<(usize, usize)> for Image<T> {
    type Output = T;
    fn index(&self, (x, y): (usize, usize)) -> &T {
        &self.data[y * self.width + x]
    }
}

impl<T> std::ops::IndexMut<(usize, usize)> for Image<T> {
    fn index_mut(&mut self, (x, y): (usize, usize)) -> &mut T {
        &mut self.data[y * self.width + x]
    }
}

/// A borrowed rectangle of an image, with a row stride.
#[derive(Clone, Copy)]
pub struct ImageView<'a, T> {
    data: &'a [T],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a, T> ImageView<'a, T> {
    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of the view.
    #[must_use]
    pub fn row(&self, y: usize) -> &'a [T] {
        let start = y * self.stride;
        &self.data[start..start + self.width]
    }

    /// The sample at `(x, y)`, or `None` outside the view.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<&'a T> {
        if x < self.width && y < self.height {
            self.data.get(y * self.stride + x)
        } else {
            None
        }
    }

    /// A sub-rectangle of this view.
    pub fn crop(&self, x: usize, y: usize, w: usize, h: usize) -> Result<ImageView<'a, T>, ImageError> {
        if x + w > self.width || y + h > self.height {
            return Err(ImageError::Crop { x, y, w, h, width: self.width, height: self.height });
        }
        let start = y * self.stride + x;
        let end = if h == 0 { start } else { start + (h - 1) * self.stride + w };
        Ok(ImageView { data: &self.data[start..end], width: w, height: h, stride: self.stride })
    }

    /// Copies the view into an owned image.
    #[must_use]
    pub fn to_image(&self) -> Image<T>
    where
        T: Clone,
    {
        let mut data = Vec::with_capacity(self.width * self.height);
        for y in 0..self.height {
            data.extend_from_slice(self.row(y));
        }
        Image { width: self.width, height: self.height, data }
    }
}

/// The size most of `sizes` have (the first of them on a tie), so that the
/// odd image out is the one blamed, not the majority. `(0, 0)` for none.
pub(crate) fn common_size(sizes: &[(usize, usize)]) -> (usize, usize) {
    // size -> (count, first index)
    let mut counts: std::collections::HashMap<(usize, usize), (usize, usize)> = std::collections::HashMap::new();
    for (i, s) in sizes.iter().enumerate() {
        counts.entry(*s).or_insert((0, i)).0 += 1;
    }
    counts.into_iter().max_by(|a, b| a.1 .0.cmp(&b.1 .0).then(b.1 .1.cmp(&a.1 .1))).map_or((0, 0), |(s, _)| s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_reads_the_right_samples() {
        let img = Image::from_fn(5, 4, |x, y| (10 * y + x) as u8);
        let v = img.crop(1, 2, 3, 2).unwrap();
        assert_eq!(v.row(0), &[21, 22, 23]);
        assert_eq!(v.row(1), &[31, 32, 33]);
        let vv = v.crop(1, 1, 2, 1).unwrap();
        assert_eq!(vv.to_image().as_slice(), &[32, 33]);
        assert!(img.crop(4, 0, 2, 1).is_err());
    }

    #[test]
    fn from_vec_checks_length() {
        assert!(Image::from_vec(3, 2, vec![0u8; 5]).is_err());
        let img = Image::from_vec(3, 2, vec![1u8; 6]).unwrap();
        assert_eq!(img[(2, 1)], 1);
        assert_eq!(img.get(3, 0), None);
    }
}
