//! The byte formats of the fuzz inputs: a [`Reader`] that turns raw bytes into the values a
//! target needs (reading zeros once the bytes run out, so every input is valid), and a
//! [`Writer`], its inverse, that the seed corpora are written with.
//!
//! Numbers come in two shapes. A *raw* value is its little-endian bits. A *number* is a tag
//! byte then a payload: most tags give an ordinary value on a grid (an `i16` times a scale), a
//! few give the values that break arithmetic (NaN, ±∞, ±0, the extremes) or raw bits, so the
//! mutator reaches both realistic geometry and the edge cases.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};

/// Tags of [`Reader::number`] below this read an `i16` on the grid.
const GRID_TAGS: u8 = 224;
/// Tags from [`GRID_TAGS`] up to this read one of [`SPECIAL`].
const SPECIAL_TAGS: u8 = 248;
/// The values a special tag picks from.
const SPECIAL: [f64; 8] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MAX,
    f64::MIN_POSITIVE,
    1e-300,
];

/// Reads values off the front of a fuzz input.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    data: &'a [u8],
}

impl<'a> Reader<'a> {
    /// A reader over `data`.
    #[must_use]
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    /// Bytes not read yet.
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether every byte has been read.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The next `n` bytes, or as many as are left.
    pub fn bytes(&mut self, n: usize) -> &'a [u8] {
        let (head, tail) = self.data.split_at(n.min(self.data.len()));
        self.data = tail;
        head
    }

    /// Everything not read yet.
    pub fn rest(&mut self) -> &'a [u8] {
        self.bytes(self.data.len())
    }

    fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0; N];
        for (o, b) in out.iter_mut().zip(self.bytes(N)) {
            *o = *b;
        }
        out
    }

    /// One byte (0 past the end).
    pub fn u8(&mut self) -> u8 {
        self.array::<1>()[0]
    }

    /// Whether the next byte is odd.
    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// A little-endian `u16`.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }

    /// A little-endian `i16`.
    pub fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.array())
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }

    /// A count below `n` (`n` > 0) from one byte, or two when `n` is over 256.
    pub fn below(&mut self, n: usize) -> usize {
        let v = if n > 256 {
            usize::from(self.u16())
        } else {
            usize::from(self.u8())
        };
        v % n.max(1)
    }

    /// A raw little-endian `f32`.
    pub fn raw_f32(&mut self) -> f32 {
        f32::from_le_bytes(self.array())
    }

    /// A raw little-endian `f64`.
    pub fn raw_f64(&mut self) -> f64 {
        f64::from_le_bytes(self.array())
    }

    /// A number: mostly `i16 × scale`, sometimes a special value or raw bits (see the module).
    pub fn number(&mut self, scale: f64) -> f64 {
        match self.u8() {
            tag if tag < GRID_TAGS => f64::from(self.i16()) * scale,
            tag if tag < SPECIAL_TAGS => SPECIAL
                .get(usize::from(tag - GRID_TAGS) % SPECIAL.len())
                .copied()
                .unwrap_or_default(),
            _ => self.raw_f64(),
        }
    }

    /// A present-or-absent number: absent when the flag byte is even.
    pub fn option_number(&mut self, scale: f64) -> Option<f64> {
        self.bool().then(|| self.number(scale))
    }

    /// Three numbers.
    pub fn vector(&mut self, scale: f64) -> Vector3<f64> {
        Vector3::new(self.number(scale), self.number(scale), self.number(scale))
    }

    /// A point on a millimetre grid (each coordinate an `i8` times `step` metres), offset.
    pub fn grid_point(&mut self, step: f32, offset: &Vector3<f32>) -> Point3<f32> {
        let mut c = || f32::from(self.u8() as i8) * step;
        Point3::new(c(), c(), c()) + offset
    }

    /// A direction from three `i8`s, normalised; +z when they are all zero.
    pub fn direction(&mut self) -> Unit<Vector3<f32>> {
        let mut c = || f32::from(self.u8() as i8);
        Unit::try_new(Vector3::new(c(), c(), c()), 1e-6).unwrap_or_else(Vector3::z_axis)
    }

    /// A pose: translation numbers (metres, millimetre grid) and a quaternion from four
    /// numbers, normalised as the wire conversion does (which may leave it NaN).
    pub fn pose(&mut self) -> Isometry3<f64> {
        let t = self.vector(1e-3);
        let q = Quaternion::new(
            self.number(1e-4),
            self.number(1e-4),
            self.number(1e-4),
            self.number(1e-4),
        );
        Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_quaternion(q))
    }
}

/// Writes fuzz inputs in [`Reader`]'s format (for the seed corpora).
#[derive(Debug, Clone, Default)]
pub struct Writer {
    out: Vec<u8>,
}

impl Writer {
    /// An empty input.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written.
    #[must_use]
    pub fn finish(self) -> Vec<u8> {
        self.out
    }

    /// Raw bytes.
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.out.extend_from_slice(bytes);
        self
    }

    /// One byte.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes(&[v])
    }

    /// A flag (`Reader::bool`).
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    /// A little-endian `u16`.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// A number on the grid of `scale`: `value` rounded to the nearest multiple.
    pub fn number(&mut self, value: f64, scale: f64) -> &mut Self {
        let steps = (value / scale)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX));
        self.u8(0).bytes(&(steps as i16).to_le_bytes())
    }

    /// A number that is `value`'s raw bits (any `f64`, NaN included).
    pub fn raw_number(&mut self, value: f64) -> &mut Self {
        self.u8(u8::MAX).bytes(&value.to_le_bytes())
    }

    /// A present number (`Reader::option_number`), or an absent one.
    pub fn option_number(&mut self, value: Option<f64>, scale: f64) -> &mut Self {
        match value {
            Some(v) => self.u8(1).number(v, scale),
            None => self.u8(0),
        }
    }

    /// Three numbers.
    pub fn vector(&mut self, v: [f64; 3], scale: f64) -> &mut Self {
        v.iter().fold(self, |w, &c| w.number(c, scale))
    }

    /// A pose from a translation (metres) and a unit quaternion (w, x, y, z).
    pub fn pose(&mut self, translation: [f64; 3], wxyz: [f64; 4]) -> &mut Self {
        self.vector(translation, 1e-3);
        wxyz.iter().fold(self, |w, &c| w.number(c, 1e-4))
    }

    /// A grid point (`Reader::grid_point`), each coordinate in steps.
    pub fn grid_point(&mut self, steps: [i8; 3]) -> &mut Self {
        steps.iter().fold(self, |w, &c| w.u8(c as u8))
    }
}
