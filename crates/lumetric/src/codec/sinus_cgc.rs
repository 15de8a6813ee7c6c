//! Sinusoidal phase shifting with a complementary Gray code (SLMaster's
//! "SinusCompleGrayCode"): N-step fringes of one pitch, unwrapped by a Gray
//! code of the fringe periods plus one extra bit of half-period blocks.
//!
//! # Patterns
//!
//! A projector `width` pixels wide carries `P = width / period_px` fringe
//! periods along x (vertical fringes). Phase frame `k` of `N` shows
//! `I_k(x) = round(127.5 + 127.5·cos(φ(x) + 2πk/N))` with SLMaster's phase
//! origin `φ(x) = 2π·(x mod p)/p − π` (p = `period_px`): φ = −π at the centre of
//! the first pixel of each period. (This is not the origin of
//! [`super::phase::projector_phase`], which is −π at the left *edge* of pixel 0
//! and, for an even fringe count, 0 there; the SLMaster fringes are that pattern
//! shifted by π and half a pixel, so this codec renders its phase frames itself.)
//!
//! The Gray frames count **blocks of p/2 pixels**: `x_block = ⌊x / (p/2)⌋`,
//! coded with `n + 1` bits where `n = gray_bits` (2^n ≥ P). The Gray frame of
//! [`FrameKind::Gray`] `{ axis: X, bit: b, inverse: false }` is white where bit
//! `b` of `gray(x_block)` is 1. Bits `n … 1` are the Gray code of the period
//! index `⌊x/p⌋` (since `gray(v) >> 1 = gray(v >> 1)`); bit 0 is the
//! complementary bit, whose edges fall in the middle of each period. For the
//! SLMaster set (p = 60, n = 5) frame `12 + i` is bit `5 − i`: frame 12 the
//! MSB (left half black), frame 16 the 60-px blocks, frame 17 the 30-px
//! complementary bit. In [`Codec::frames`] order: the N phase frames, then the
//! Gray frames MSB first.
//!
//! # Decoding (SLMaster's rule)
//!
//! - Wrapped phase from the N steps: with `S = Σ I_k sin δ_k`,
//!   `C = Σ I_k cos δ_k`, `φ = atan2(−S, C)` (= SLMaster's `−atan2(S, C)`),
//!   modulation `B = (2/N)·√(S² + C²)`, offset `A = mean(I_k)`.
//! - Each Gray frame is 1 where it is brighter than A.
//! - `K1` = Gray→binary of bits `n … 1` (the period index), `V` = Gray→binary
//!   of all `n + 1` bits (the half-period block), `K2 = ⌊(V + 1)/2⌋`.
//! - Fringe order `K = K2` if `φ ≤ −π/2`, `K2 − 1` if `φ ≥ π/2`, else `K1`: near
//!   a period boundary (where K1's edge lies and may be blurred) the order comes
//!   from the complementary code, whose edges lie mid-period.
//! - `Φ = φ + 2πK + π` and `x_p = Φ/(2π)·p`.
//!
//! # Pixel centres
//!
//! The projector shows `φ(x)` at pixel index `x`, with φ = −π at `x = 0`, so the
//! decoded `x_p` of a camera pixel that sees the centre of projector column `c`
//! is `c`: SLMaster's `x_p` already follows lumetric's convention (pixel centres
//! at integers) and needs no −½ shift.
//!
//! # Sub-sets of the phase steps
//!
//! [`SinusCgc::with_phase_subset`] decodes from equally spaced steps only (e.g.
//! frames 0, 4, 8 of 12: shifts 0, 2π/3, 4π/3, an exact 3-step set); the Gray
//! frames are then thresholded at the subset's mean.
//!
//! # Validity
//!
//! A pixel is [`Status::Valid`] unless
//! - a phase sample used is at the sensor's maximum: [`Status::Saturated`] (the
//!   Gray frames are binary decisions, which saturation does not bias);
//! - `B < min_modulation` (default 5 grey levels): [`Status::LowContrast`];
//! - optionally (`min_gray_margin > 0`, default off) some Gray frame lies within
//!   `min_gray_margin` of A: [`Status::LowContrast`]. This also masks the blurred
//!   stripe edges, which the complementary rule tolerates, so it costs valid
//!   pixels on every edge; use it only to reject dim regions the B test passes;
//! - `x_p` lies outside the projector, `[−½, width − ½]`: [`Status::OutOfRange`].

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;

use super::gray::{gray_decode, gray_encode};
use super::{Axis, Codec, Correspondence, DecodeError, FrameKind, Status};
use crate::frames::FrameStack;
use crate::image::Image;

/// Decoding thresholds of [`SinusCgc`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinusCgcThresholds {
    /// Smallest fringe modulation B, grey levels. Default 5.
    pub min_modulation: f32,
    /// Smallest |Gray frame − A| over the Gray frames, grey levels; 0 turns the
    /// check off (the default).
    pub min_gray_margin: f32,
}

impl Default for SinusCgcThresholds {
    fn default() -> Self {
        Self { min_modulation: 5.0, min_gray_margin: 0.0 }
    }
}

/// The complementary-Gray-code + phase-shift codec (vertical fringes).
#[derive(Debug, Clone, PartialEq)]
pub struct SinusCgc {
    width: u32,
    height: u32,
    period_px: u32,
    steps: u32,
    gray_bits: u32,
    /// Phase steps used when decoding (all `0..steps` unless a subset was chosen).
    subset: Vec<u32>,
    /// Decoding thresholds.
    pub thresholds: SinusCgcThresholds,
}

/// Everything [`SinusCgc`] decoding measures per camera pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct SinusCgcMaps {
    /// Wrapped phase φ in (−π, π], rad.
    pub wrapped: Image<f32>,
    /// Fringe order K (the period index).
    pub order: Image<i32>,
    /// Modulation B, grey levels.
    pub modulation: Image<f32>,
    /// Offset A (mean of the phase samples used), grey levels.
    pub offset: Image<f32>,
    /// [`Status`] code per pixel.
    pub status: Image<u8>,
    /// Projector x, pixel centres at integers (NaN where invalid).
    pub proj_x: Image<f32>,
}

/// Frame indices of one decode: the phase frames used and the Gray frames MSB first.
struct Plan {
    phase: Vec<usize>,
    /// `(sin δ, cos δ)` of each phase frame used.
    shifts: Vec<(f32, f32)>,
    gray: Vec<usize>,
}

/// SLMaster's fringe order from the wrapped phase φ and the two Gray orders:
/// `K2` if `φ ≤ −π/2`, `K2 − 1` if `φ ≥ π/2`, else `K1`.
#[must_use]
#[inline]
pub fn fringe_order(phi: f32, k1: i32, k2: i32) -> i32 {
    if phi <= -std::f32::consts::FRAC_PI_2 {
        k2
    } else if phi >= std::f32::consts::FRAC_PI_2 {
        k2 - 1
    } else {
        k1
    }
}

/// Projector coordinate of wrapped phase φ in fringe order `k` for a pitch of
/// `period_px`: `(φ + 2πk + π)/(2π)·p`.
#[must_use]
#[inline]
pub fn coordinate(phi: f64, k: i32, period_px: u32) -> f64 {
    (phi + TAU * f64::from(k) + PI) / TAU * f64::from(period_px)
}

impl SinusCgc {
    /// A codec for a `width` × `height` projector with fringes of `period_px`
    /// (even, dividing `width`), `steps` phase shifts (≥ 3) and `gray_bits` Gray
    /// bits for the periods (2^gray_bits ≥ width / period_px) plus the
    /// complementary bit.
    pub fn new(width: u32, height: u32, period_px: u32, steps: u32, gray_bits: u32) -> Result<Self, DecodeError> {
        if width == 0 || height == 0 {
            return Err(DecodeError::Parameter {
                name: "projector size",
                why: format!("{width}x{height}, expected > 0"),
            });
        }
        if period_px < 4 || period_px % 2 != 0 || width % period_px != 0 {
            return Err(DecodeError::Parameter {
                name: "period_px",
                why: format!("{period_px}, expected an even pitch ≥ 4 px that divides the width {width}"),
            });
        }
        if steps < 3 {
            return Err(DecodeError::Parameter {
                name: "steps",
                why: format!("{steps}: phase shifting needs at least 3 steps"),
            });
        }
        crate::limits::check("phase steps", u64::from(steps), crate::limits::Limit::Steps)?;
        let periods = width / period_px;
        if gray_bits == 0 || gray_bits > 30 || (1u64 << gray_bits) < u64::from(periods) {
            return Err(DecodeError::Parameter {
                name: "gray_bits",
                why: format!("{gray_bits}, expected 1..=30 bits that count the {periods} periods"),
            });
        }
        Ok(Self {
            width,
            height,
            period_px,
            steps,
            gray_bits,
            subset: (0..steps).collect(),
            thresholds: SinusCgcThresholds::default(),
        })
    }

    /// The parameters of the SLMaster set: 1920×1080, 60 px pitch (32 periods),
    /// 12 steps, 5 Gray bits + the complementary bit.
    #[must_use]
    pub fn slmaster() -> Self {
        Self {
            width: 1920,
            height: 1080,
            period_px: 60,
            steps: 12,
            gray_bits: 5,
            subset: (0..12).collect(),
            thresholds: SinusCgcThresholds::default(),
        }
    }

    /// Decodes with only the phase steps `subset` (at least 3, equally spaced
    /// around the circle, e.g. `[0, 4, 8]` of 12); the other phase frames may be
    /// present in the capture and are ignored.
    pub fn with_phase_subset(mut self, subset: &[u32]) -> Result<Self, DecodeError> {
        let mut s = subset.to_vec();
        s.sort_unstable();
        s.dedup();
        let n = u32::try_from(s.len()).unwrap_or(u32::MAX);
        let bad = |why: String| Err(DecodeError::Parameter { name: "phase subset", why });
        if n < 3 || s.len() != subset.len() {
            return bad(format!("{}, expected at least 3 distinct steps", super::phase::list(subset)));
        }
        if s.iter().any(|&k| k >= self.steps) {
            return bad(format!("{}, expected steps below {}", super::phase::list(subset), self.steps));
        }
        if self.steps % n != 0 || s.windows(2).any(|w| w[1] - w[0] != self.steps / n) {
            return bad(format!(
                "{}, expected {n} steps equally spaced among {}",
                super::phase::list(subset),
                self.steps
            ));
        }
        self.subset = s;
        Ok(self)
    }

    /// The phase steps used when decoding.
    #[must_use]
    pub fn phase_subset(&self) -> &[u32] {
        &self.subset
    }

    /// Fringe pitch, projector pixels.
    #[must_use]
    pub fn period_px(&self) -> u32 {
        self.period_px
    }

    /// Fringe periods across the width.
    #[must_use]
    pub fn periods(&self) -> u32 {
        self.width / self.period_px
    }

    /// Phase steps N.
    #[must_use]
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Gray bits of the periods (the complementary bit not counted).
    #[must_use]
    pub fn gray_bits(&self) -> u32 {
        self.gray_bits
    }

    /// Frame kinds in SLMaster's file order (`0.bmp … `): the N phase steps, then
    /// the Gray bits MSB first, the complementary bit (bit 0) last.
    #[must_use]
    pub fn layout_kinds(&self) -> Vec<FrameKind> {
        let phase = (0..self.steps).map(|step| self.phase_kind(step));
        let gray = (0..=self.gray_bits).rev().map(|bit| FrameKind::Gray { axis: Axis::X, bit, inverse: false });
        phase.chain(gray).collect()
    }

    fn phase_kind(&self, step: u32) -> FrameKind {
        FrameKind::Phase { axis: Axis::X, periods: self.periods(), step, steps: self.steps }
    }

    fn plan(&self, kinds: &[FrameKind], n_frames: usize) -> Result<Plan, DecodeError> {
        if kinds.len() != n_frames {
            return Err(DecodeError::FrameCount { got: n_frames, want: kinds.len() });
        }
        let find = |k: FrameKind| {
            kinds.iter().position(|q| *q == k).ok_or_else(|| DecodeError::MissingFrame { what: k.describe() })
        };
        let phase = self.subset.iter().map(|&s| find(self.phase_kind(s))).collect::<Result<Vec<_>, _>>()?;
        let shifts = self
            .subset
            .iter()
            .map(|&s| {
                let d = TAU * f64::from(s) / f64::from(self.steps);
                (d.sin() as f32, d.cos() as f32)
            })
            .collect();
        let gray = (0..=self.gray_bits)
            .rev()
            .map(|bit| find(FrameKind::Gray { axis: Axis::X, bit, inverse: false }))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Plan { phase, shifts, gray })
    }

    /// Decodes every map of a capture whose frame `i` is of kind `kinds[i]`.
    pub fn decode_maps(&self, frames: &FrameStack, kinds: &[FrameKind]) -> Result<SinusCgcMaps, DecodeError> {
        let plan = self.plan(kinds, frames.len())?;
        Ok(match frames {
            FrameStack::U8(f) => {
                super::phase::one_size(f)?;
                self.decode_stack(&plan, f, 255.0)
            }
            FrameStack::U16(f) => {
                super::phase::one_size(f)?;
                self.decode_stack(&plan, f, 65535.0)
            }
        })
    }

    fn decode_stack<T: Copy + Send + Sync + Into<f32>>(
        &self,
        plan: &Plan,
        frames: &[Image<T>],
        max: f32,
    ) -> SinusCgcMaps {
        let (w, h) = frames.first().map_or((0, 0), Image::size);
        let mut maps = SinusCgcMaps {
            wrapped: Image::new(w, h, 0.0),
            order: Image::new(w, h, 0),
            modulation: Image::new(w, h, 0.0),
            offset: Image::new(w, h, 0.0),
            status: Image::new(w, h, 0),
            proj_x: Image::new(w, h, f32::NAN),
        };
        if w == 0 {
            return maps;
        }
        let n = plan.phase.len() as f32;
        let t = self.thresholds;
        let x_max = f64::from(self.width) - 0.5;
        let SinusCgcMaps { wrapped, order, modulation, offset, status, proj_x } = &mut maps;
        wrapped
            .as_mut_slice()
            .par_chunks_mut(w)
            .zip(order.as_mut_slice().par_chunks_mut(w))
            .zip(modulation.as_mut_slice().par_chunks_mut(w))
            .zip(offset.as_mut_slice().par_chunks_mut(w))
            .zip(status.as_mut_slice().par_chunks_mut(w).zip(proj_x.as_mut_slice().par_chunks_mut(w)))
            .enumerate()
            .for_each(|(y, ((((wr, or), mr), ar), (sr, pr)))| {
                let phase_rows: Vec<&[T]> = plan.phase.iter().map(|&i| frames[i].row(y)).collect();
                let gray_rows: Vec<&[T]> = plan.gray.iter().map(|&i| frames[i].row(y)).collect();
                for x in 0..w {
                    let (mut s, mut c, mut a) = (0f32, 0f32, 0f32);
                    let mut saturated = false;
                    for (row, &(sn, cs)) in phase_rows.iter().zip(&plan.shifts) {
                        let v: f32 = row[x].into();
                        saturated |= v >= max;
                        s += v * sn;
                        c += v * cs;
                        a += v;
                    }
                    a /= n;
                    let phi = (-s).atan2(c);
                    let b = 2.0 / n * (s * s + c * c).sqrt();
                    // Gray bits MSB first: the code of the half-period block.
                    let mut code = 0u32;
                    let mut margin = f32::INFINITY;
                    for row in &gray_rows {
                        let v: f32 = row[x].into();
                        code = (code << 1) | u32::from(v > a);
                        margin = margin.min((v - a).abs());
                    }
                    let k1 = gray_decode(code >> 1) as i32;
                    let k2 = gray_decode(code).div_ceil(2) as i32; // K2 = (V + 1) div 2
                    let k = fringe_order(phi, k1, k2);
                    let xp = coordinate(f64::from(phi), k, self.period_px);
                    let st = if saturated {
                        Status::Saturated
                    } else if b < t.min_modulation || (t.min_gray_margin > 0.0 && margin < t.min_gray_margin) {
                        Status::LowContrast
                    } else if !(-0.5..=x_max).contains(&xp) {
                        Status::OutOfRange
                    } else {
                        Status::Valid
                    };
                    wr[x] = phi;
                    or[x] = k;
                    mr[x] = b;
                    ar[x] = a;
                    sr[x] = st as u8;
                    pr[x] = if st == Status::Valid { xp as f32 } else { f32::NAN };
                }
            });
        maps
    }

    /// The correspondence of decoded maps. Quality is the modulation B; texture
    /// is `2B`, the fringe's peak-to-peak, which stands for white − black.
    #[must_use]
    pub fn correspondence(&self, maps: &SinusCgcMaps) -> Correspondence {
        Correspondence {
            proj_x: Some(maps.proj_x.clone()),
            proj_y: None,
            status: maps.status.clone(),
            quality: maps.modulation.clone(),
            texture: maps.modulation.map(|&b| 2.0 * b),
            projector_size: (self.width, self.height),
        }
    }
}

impl Codec for SinusCgc {
    fn name(&self) -> &'static str {
        "sinus-cgc"
    }

    fn projector_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// [`SinusCgc::layout_kinds`]: the phase steps, then the Gray bits MSB first.
    fn frames(&self) -> Vec<FrameKind> {
        self.layout_kinds()
    }

    /// This codec's phase and Gray frames with its own phase origin and
    /// half-period blocks (see the module docs); other kinds as
    /// [`super::render_pattern`] draws them.
    fn pattern(&self, kind: &FrameKind) -> Image<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        let p = self.period_px;
        let line: Vec<u8> = match *kind {
            FrameKind::Phase { axis: Axis::X, periods, step, steps }
                if periods == self.periods() && steps == self.steps && step < steps =>
            {
                let delta = TAU * f64::from(step) / f64::from(steps);
                (0..self.width)
                    .map(|x| {
                        let phi = TAU * f64::from(x % p) / f64::from(p) - PI;
                        (127.5 + 127.5 * (phi + delta).cos()).round().clamp(0.0, 255.0) as u8
                    })
                    .collect()
            }
            FrameKind::Gray { axis: Axis::X, bit, inverse } if bit <= self.gray_bits => (0..self.width)
                .map(|x| {
                    let on = (gray_encode(x / (p / 2)) >> bit) & 1 == 1;
                    if on != inverse {
                        255
                    } else {
                        0
                    }
                })
                .collect(),
            _ => return super::render_pattern(kind, self.width, self.height),
        };
        let mut img = Image::new(w, h, 0u8);
        for y in 0..h {
            img.row_mut(y).copy_from_slice(&line);
        }
        img
    }

    fn decode(&self, frames: &FrameStack, kinds: &[FrameKind]) -> Result<Correspondence, DecodeError> {
        let maps = self.decode_maps(frames, kinds)?;
        Ok(self.correspondence(&maps))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera that sees the projector 1:1 at 80 % of its range plus 20 grey levels.
    fn seen(codec: &SinusCgc) -> FrameStack {
        FrameStack::U8(codec.patterns().iter().map(|p| p.map(|&v| (f32::from(v) * 0.8 + 20.0) as u8)).collect())
    }

    #[test]
    fn slmaster_layout_is_twelve_steps_then_gray_msb_first() {
        let c = SinusCgc::slmaster();
        let k = c.frames();
        assert_eq!(k.len(), 18);
        assert_eq!(k[4], FrameKind::Phase { axis: Axis::X, periods: 32, step: 4, steps: 12 });
        assert_eq!(k[12], FrameKind::Gray { axis: Axis::X, bit: 5, inverse: false });
        assert_eq!(k[17], FrameKind::Gray { axis: Axis::X, bit: 0, inverse: false });
        // Frame 12: left half black, right half white; frame 16: 60-px blocks;
        // frame 17: 30-px blocks.
        let msb = c.pattern(&k[12]);
        assert_eq!((msb[(959, 0)], msb[(960, 0)]), (0, 255));
        let edges = |img: &Image<u8>| (1..1920).filter(|&x| img[(x, 0)] != img[(x - 1, 0)]).collect::<Vec<_>>();
        // (A Gray LSB changes every other block: stripes of 2 blocks after the first.)
        let e16 = edges(&c.pattern(&k[16]));
        assert_eq!(e16.len(), 16);
        assert!(e16.iter().all(|&x| x % 120 == 60), "{e16:?}");
        let e17 = edges(&c.pattern(&k[17]));
        assert_eq!(e17.len(), 32);
        assert!(e17.iter().all(|&x| x % 60 == 30), "{e17:?}");
        // Phase step 0 is darkest (φ = −π) at the first pixel of every period.
        let p0 = c.pattern(&k[0]);
        assert_eq!((p0[(0, 0)], p0[(60, 0)], p0[(30, 0)]), (0, 0, 255));
    }

    #[test]
    fn ideal_patterns_decode_to_the_projector_column() {
        for codec in [SinusCgc::slmaster(), SinusCgc::new(240, 4, 12, 4, 5).unwrap()] {
            let kinds = codec.frames();
            let maps = codec.decode_maps(&seen(&codec), &kinds).unwrap();
            let w = codec.projector_size().0 as usize;
            for x in 0..w {
                assert_eq!(maps.status[(x, 2)], Status::Valid as u8, "x {x}");
                let err = (maps.proj_x[(x, 2)] - x as f32).abs();
                assert!(err < 0.05 * codec.period_px() as f32 / 12.0 + 0.02, "x {x}: {}", maps.proj_x[(x, 2)]);
                // At a period's first pixel φ ≈ ±π: the order may be K − 1 with φ = +π.
                if x as u32 % codec.period_px() != 0 {
                    assert_eq!(maps.order[(x, 2)], (x as u32 / codec.period_px()) as i32, "x {x}");
                }
            }
        }
    }

    #[test]
    fn three_step_subset_matches_twelve_steps() {
        let codec = SinusCgc::slmaster();
        let kinds = codec.frames();
        let frames = seen(&codec);
        let all = codec.decode_maps(&frames, &kinds).unwrap();
        let sub = codec.clone().with_phase_subset(&[0, 4, 8]).unwrap().decode_maps(&frames, &kinds).unwrap();
        for x in 0..1920 {
            let d = all.wrapped[(x, 1)] - sub.wrapped[(x, 1)];
            let d = d.sin().atan2(d.cos());
            assert!(d.abs() < 0.02, "x {x}: {d}");
            assert!((all.proj_x[(x, 1)] - sub.proj_x[(x, 1)]).abs() < 0.2, "x {x}");
        }
        // A subset of 3 frames only needs those frames and the Gray frames.
        let kinds3: Vec<FrameKind> = [0usize, 4, 8, 12, 13, 14, 15, 16, 17].iter().map(|&i| kinds[i]).collect();
        let FrameStack::U8(f) = &frames else { unreachable!() };
        let f3 = FrameStack::U8([0usize, 4, 8, 12, 13, 14, 15, 16, 17].iter().map(|&i| f[i].clone()).collect());
        let only3 = codec.clone().with_phase_subset(&[8, 0, 4]).unwrap().decode_maps(&f3, &kinds3).unwrap();
        assert_eq!(only3.proj_x, sub.proj_x);
        assert!(codec.decode_maps(&f3, &kinds3).is_err());
    }

    #[test]
    fn blurred_gray_edges_are_tolerated_by_the_complementary_bit() {
        // Shift every Gray edge by 8 px (the rule tolerates up to a quarter
        // period, 15 px): K1 is then wrong just before each period boundary and
        // K2 just before each mid-period, yet the rule picks a right one everywhere.
        let codec = SinusCgc::slmaster();
        let kinds = codec.frames();
        let FrameStack::U8(mut f) = seen(&codec) else { unreachable!() };
        for img in f.iter_mut().skip(12) {
            for y in 0..img.height() {
                let row = img.row_mut(y);
                let orig = row.to_vec();
                for x in 0..1920 {
                    row[x] = orig[(x + 8).min(1919)];
                }
            }
        }
        let maps = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap();
        for x in 0..1910 {
            assert!((maps.proj_x[(x, 0)] - x as f32).abs() < 0.1, "x {x}: {}", maps.proj_x[(x, 0)]);
        }
    }

    #[test]
    fn flat_saturated_and_dim_pixels_are_masked() {
        let mut codec = SinusCgc::new(240, 4, 12, 4, 5).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(mut f) = seen(&codec) else { unreachable!() };
        for img in f.iter_mut() {
            img[(0, 1)] = 90; // flat: no modulation
        }
        f[3][(7, 1)] = 255; // one saturated phase sample
        f[9][(9, 1)] = 255; // a saturated Gray sample (bit 0, already 1 there) does not matter
        let maps = codec.decode_maps(&FrameStack::U8(f.clone()), &kinds).unwrap();
        assert_eq!(maps.status[(0, 1)], Status::LowContrast as u8);
        assert!(maps.proj_x[(0, 1)].is_nan());
        assert_eq!(maps.status[(7, 1)], Status::Saturated as u8);
        assert_eq!(maps.status[(9, 1)], Status::Valid as u8);
        // The Gray margin check, when on, masks a Gray sample close to A.
        let a = maps.offset[(50, 1)];
        f[7][(50, 1)] = a.round() as u8;
        codec.thresholds.min_gray_margin = 3.0;
        let maps = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap();
        assert_eq!(maps.status[(50, 1)], Status::LowContrast as u8);
        assert_eq!(maps.status[(51, 1)], Status::Valid as u8);
    }

    #[test]
    fn codes_past_the_projector_are_out_of_range() {
        // 3 periods of 8 px coded with 2 bits: the code of a 4th period is past the edge.
        let codec = SinusCgc::new(24, 2, 8, 4, 2).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(mut f) = seen(&codec) else { unreachable!() };
        // Pixel 1 of row 0 sees the Gray code of block 7 (period 3) instead of block 0.
        let g = gray_encode(7);
        for (i, bit) in (0..=2u32).rev().enumerate() {
            f[4 + i][(1, 0)] = if (g >> bit) & 1 == 1 { 220 } else { 20 };
        }
        let maps = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap();
        assert_eq!(maps.status[(1, 0)], Status::OutOfRange as u8, "x_p {}", maps.order[(1, 0)]);
        assert_eq!(maps.status[(1, 1)], Status::Valid as u8);
    }

    #[test]
    fn wrong_frame_count_and_missing_kinds_are_errors() {
        let codec = SinusCgc::slmaster();
        let kinds = codec.frames();
        let FrameStack::U8(f) = seen(&codec) else { unreachable!() };
        let e = codec.decode(&FrameStack::U8(f[..17].to_vec()), &kinds).unwrap_err();
        assert_eq!(e, DecodeError::FrameCount { got: 17, want: 18 });
        assert_eq!(e.to_string(), "the capture has 17 frames, the codec expects 18");
        let mut bad = kinds.clone();
        bad[17] = FrameKind::White;
        let e = codec.decode(&FrameStack::U8(f.clone()), &bad).unwrap_err();
        assert_eq!(e.to_string(), "the capture has no gray x bit 0 frame");
        let mut bad = kinds.clone();
        bad[5] = FrameKind::Phase { axis: Axis::X, periods: 16, step: 5, steps: 12 };
        let e = codec.decode(&FrameStack::U8(f), &bad).unwrap_err();
        assert_eq!(e.to_string(), "the capture has no phase x 32 periods step 5 of 12 frame");
    }

    #[test]
    fn step_counts_over_the_limit_and_mixed_stacks_are_errors() {
        let e = SinusCgc::new(1920, 1080, 60, u32::MAX, 5).unwrap_err().to_string();
        assert!(e.contains("--limit steps="), "{e}");
        let codec = SinusCgc::new(240, 4, 12, 4, 5).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(mut f) = seen(&codec) else { unreachable!() };
        f[6] = Image::new(240, 2, 0);
        let e = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap_err().to_string();
        assert!(e.contains("frame 6 is 240x2, frame 0 is 240x4"), "{e}");
        let long: Vec<u32> = (0..10_000).collect();
        let e = SinusCgc::slmaster().with_phase_subset(&long).unwrap_err().to_string();
        assert!(e.len() < 200, "{e}");
    }

    #[test]
    fn bad_parameters_are_errors() {
        let msg = |r: Result<SinusCgc, DecodeError>| r.unwrap_err().to_string();
        assert!(msg(SinusCgc::new(1920, 1080, 61, 12, 5)).contains("even pitch"));
        assert!(msg(SinusCgc::new(1900, 1080, 60, 12, 5)).contains("divides the width 1900"));
        assert!(msg(SinusCgc::new(1920, 1080, 60, 2, 5)).contains("at least 3"));
        assert!(msg(SinusCgc::new(1920, 1080, 60, 12, 4)).contains("count the 32 periods"));
        assert!(msg(SinusCgc::new(0, 1080, 60, 12, 5)).contains("expected > 0"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4])).contains("at least 3"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4, 4, 8])).contains("distinct"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4, 12])).contains("below 12"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 3, 8])).contains("equally spaced"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 2, 4, 6, 8])).contains("equally spaced"));
        assert_eq!(SinusCgc::slmaster().with_phase_subset(&[1, 5, 9]).unwrap().phase_subset(), &[1, 5, 9]);
        assert_eq!(SinusCgc::new(1920, 1080, 60, 12, 5).unwrap(), SinusCgc::slmaster());
    }

    proptest::proptest! {
        #[test]
        fn the_rule_tolerates_gray_edges_off_by_less_than_a_quarter_period(x in 0u32..1920, e in -14i32..15) {
            // The Gray code seen at x + e (an edge misplaced by e px), the phase at x.
            let xe = (x as i32 + e).clamp(0, 1919) as u32;
            let code = gray_encode(xe / 30);
            let k1 = gray_decode(code >> 1) as i32;
            let k2 = gray_decode(code).div_ceil(2) as i32;
            let phi = TAU * f64::from(x % 60) / 60.0 - PI;
            let xp = coordinate(phi, fringe_order(phi as f32, k1, k2), 60);
            proptest::prop_assert!((xp - f64::from(x)).abs() < 1e-6, "x {} e {}: {}", x, e, xp);
        }
    }

    #[test]
    fn sixteen_bit_frames_decode_like_eight_bit() {
        let codec = SinusCgc::new(240, 2, 12, 4, 5).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(f) = seen(&codec) else { unreachable!() };
        let f16 = FrameStack::U16(f.iter().map(|i| i.map(|&v| u16::from(v) * 256)).collect());
        let mut c16 = codec.clone();
        c16.thresholds.min_modulation *= 256.0;
        let a = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap();
        let b = c16.decode_maps(&f16, &kinds).unwrap();
        assert_eq!(a.status, b.status);
        assert_eq!(a.order, b.order);
        for (p, q) in a.proj_x.as_slice().iter().zip(b.proj_x.as_slice()) {
            assert!((p - q).abs() < 1e-3);
        }
    }

    #[test]
    fn the_order_rule_and_coordinate() {
        assert_eq!(fringe_order(-3.0, 4, 7), 7);
        assert_eq!(fringe_order(3.0, 4, 7), 6);
        assert_eq!(fringe_order(0.3, 4, 7), 4);
        assert!((coordinate(-PI, 0, 60)).abs() < 1e-12);
        // φ ≈ +π at the start of period 1 with K2 = 1 gives x_p = 60, as does φ = −π.
        assert!((coordinate(PI, fringe_order(std::f32::consts::PI, 1, 1), 60) - 60.0).abs() < 1e-9);
        assert!((coordinate(-PI, fringe_order(-std::f32::consts::PI, 0, 1), 60) - 60.0).abs() < 1e-9);
    }
}
