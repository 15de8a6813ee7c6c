//! SLMaster's "SinusCompleGrayCode" as a preset of the general
//! [`super::hybrid::HybridCode`]: N-step fringes of one period, unwrapped by a
//! Gray code of the fringe periods plus one extra bit of half-period blocks.
//!
//! There is no decoding here: this module names the preset and keeps the
//! names older code used (`SinusCgc`, `SinusCgcMaps`, `SinusCgcThresholds`);
//! the manifest codec name `sinus-cgc` is an alias of `hybrid` with
//! `block_px = period_px / 2` (see `docs/capture-manifest.md`).
//!
//! # The SLMaster set
//!
//! A projector `width` pixels wide carries `P = width / period_px` fringe
//! periods along x. Phase frame `k` of `N` shows
//! `I_k(x) = round(127.5 + 127.5·cos(φ(x) + 2πk/N))` with SLMaster's phase
//! origin `φ(x) = 2π·(x mod p)/p − π`: φ = −π at the centre of the first pixel
//! of each period (phase origin 0, shift sign +1). (This is not the origin of
//! [`super::phase::projector_phase`], which is −π at the left *edge* of pixel 0
//! and, for an even fringe count, 0 there.)
//!
//! The Gray frames count **blocks of p/2 pixels** with `n + 1` bits, `n =
//! gray_bits` (2^n ≥ P): bits `n … 1` are the Gray code of the period index,
//! bit 0 the complementary bit. For the SLMaster set (p = 60, n = 5) frame
//! `12 + i` is bit `5 − i`: frame 12 the MSB (left half black), frame 16 the
//! 60-px blocks, frame 17 the 30-px complementary bit. Frame order: the N
//! phase frames, then the Gray frames MSB first.
//!
//! Decoding is [`super::hybrid`]'s: with half-period blocks its order rule is
//! SLMaster's ([`fringe_order`]), and `x_p = (φ + 2πK + π)/(2π)·p` is already
//! in lumetric's convention (pixel centres at integers).

pub use super::hybrid::{
    coordinate, fringe_order, HybridCode as SinusCgc, HybridMaps as SinusCgcMaps,
    HybridThresholds as SinusCgcThresholds,
};
use super::hybrid::{HybridCode, HybridMaps, HybridParams};
use super::{Axis, Correspondence, DecodeError, FrameKind};
use crate::frames::FrameStack;

impl HybridCode {
    /// SLMaster's layout for a `width` × `height` projector: columns, fringes of
    /// `period_px` (even), `steps` shifts (≥ 3), and `gray_bits` Gray bits over
    /// the periods (2^gray_bits ≥ ⌈width / period_px⌉) plus the complementary bit.
    pub fn sinus_cgc(width: u32, height: u32, period_px: u32, steps: u32, gray_bits: u32) -> Result<Self, DecodeError> {
        if period_px < 2 || period_px % 2 != 0 {
            return Err(DecodeError::Parameter {
                name: "period_px",
                why: format!("{period_px}, expected an even period (the complementary bit halves it)"),
            });
        }
        let periods = width.div_ceil(period_px);
        if gray_bits == 0 || gray_bits >= super::hybrid::MAX_GRAY_BITS || (1u64 << gray_bits) < u64::from(periods) {
            return Err(DecodeError::Parameter {
                name: "gray_bits",
                why: format!(
                    "{gray_bits}, expected 1..{} bits that count the {periods} periods",
                    super::hybrid::MAX_GRAY_BITS
                ),
            });
        }
        HybridCode::new(HybridParams {
            block_px: period_px / 2,
            gray_bits: Some(gray_bits + 1),
            ..HybridParams::columns(width, height, period_px, steps)
        })
    }

    /// The parameters of the SLMaster set: 1920×1080, 60 px period (32 periods),
    /// 12 steps, 5 Gray bits + the complementary bit.
    #[must_use]
    pub fn slmaster() -> Self {
        // The parameters are constants that `sinus_cgc` accepts (a unit test checks it).
        Self::sinus_cgc(1920, 1080, 60, 12, 5).unwrap_or_else(|_| unreachable!("SLMaster's parameters are valid"))
    }

    /// The frame kinds in the codec's order ([`super::Codec::frames`]): for the
    /// SLMaster preset its file order (`0.bmp …`).
    #[must_use]
    pub fn layout_kinds(&self) -> Vec<FrameKind> {
        super::Codec::frames(self)
    }

    /// Decodes the first coded axis (columns for the SLMaster preset).
    pub fn decode_maps(&self, frames: &FrameStack, kinds: &[FrameKind]) -> Result<HybridMaps, DecodeError> {
        let axis = self.axes().next().unwrap_or(Axis::X);
        self.decode_axis(frames, kinds, axis)
    }

    /// The correspondence of one axis's maps.
    #[must_use]
    pub fn correspondence(&self, maps: &HybridMaps) -> Correspondence {
        match maps.axis {
            Axis::X => self.correspondence_of(Some(maps), None),
            Axis::Y => self.correspondence_of(None, Some(maps)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::gray::{gray_decode, gray_encode};
    use crate::codec::{Codec, Status};
    use crate::image::Image;
    use std::f64::consts::{PI, TAU};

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
        for codec in [SinusCgc::slmaster(), SinusCgc::sinus_cgc(240, 4, 12, 4, 5).unwrap()] {
            let kinds = codec.frames();
            let maps = codec.decode_maps(&seen(&codec), &kinds).unwrap();
            let w = codec.projector_size().0 as usize;
            for x in 0..w {
                assert_eq!(maps.status[(x, 2)], Status::Valid as u8, "x {x}");
                let err = (maps.coord[(x, 2)] - x as f32).abs();
                assert!(err < 0.05 * codec.period_px() as f32 / 12.0 + 0.02, "x {x}: {}", maps.coord[(x, 2)]);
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
            assert!((all.coord[(x, 1)] - sub.coord[(x, 1)]).abs() < 0.2, "x {x}");
        }
        // A subset of 3 frames only needs those frames and the Gray frames.
        let kinds3: Vec<FrameKind> = [0usize, 4, 8, 12, 13, 14, 15, 16, 17].iter().map(|&i| kinds[i]).collect();
        let FrameStack::U8(f) = &frames else { unreachable!() };
        let f3 = FrameStack::U8([0usize, 4, 8, 12, 13, 14, 15, 16, 17].iter().map(|&i| f[i].clone()).collect());
        let only3 = codec.clone().with_phase_subset(&[8, 0, 4]).unwrap().decode_maps(&f3, &kinds3).unwrap();
        assert_eq!(only3.coord, sub.coord);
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
            assert!((maps.coord[(x, 0)] - x as f32).abs() < 0.1, "x {x}: {}", maps.coord[(x, 0)]);
        }
    }

    #[test]
    fn flat_saturated_and_dim_pixels_are_masked() {
        let mut codec = SinusCgc::sinus_cgc(240, 4, 12, 4, 5).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(mut f) = seen(&codec) else { unreachable!() };
        for img in f.iter_mut() {
            img[(0, 1)] = 90; // flat: no modulation
        }
        f[3][(7, 1)] = 255; // one saturated phase sample
        f[9][(9, 1)] = 255; // a saturated Gray sample (bit 0, already 1 there) does not matter
        let maps = codec.decode_maps(&FrameStack::U8(f.clone()), &kinds).unwrap();
        assert_eq!(maps.status[(0, 1)], Status::LowContrast as u8);
        assert!(maps.coord[(0, 1)].is_nan());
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
        let codec = SinusCgc::sinus_cgc(24, 2, 8, 4, 2).unwrap();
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
        assert_eq!(
            e.to_string(),
            "frame[5] is a phase x 16 periods step 5 of 12 frame, which this codec does not use: the phase frames \
             along x are 32 periods, steps 0..12"
        );
    }

    #[test]
    fn step_counts_over_the_limit_and_mixed_stacks_are_errors() {
        let e = SinusCgc::sinus_cgc(1920, 1080, 60, u32::MAX, 5).unwrap_err().to_string();
        assert!(e.contains("--limit steps="), "{e}");
        let codec = SinusCgc::sinus_cgc(240, 4, 12, 4, 5).unwrap();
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
        assert!(msg(SinusCgc::sinus_cgc(1920, 1080, 61, 12, 5)).contains("61, expected an even period"));
        // The width need not be a multiple of the period: 1900 px hold 31 whole periods and a partial one.
        assert_eq!(SinusCgc::sinus_cgc(1900, 1080, 60, 12, 5).unwrap().periods(Axis::X), 32);
        assert!(msg(SinusCgc::sinus_cgc(1920, 1080, 60, 2, 5)).contains("at least 3"));
        assert!(msg(SinusCgc::sinus_cgc(1920, 1080, 60, 12, 4)).contains("count the 32 periods"));
        assert!(msg(SinusCgc::sinus_cgc(0, 1080, 60, 12, 5)).contains("0x1080, expected 1..=65536"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4])).contains("at least 3"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4, 4, 8])).contains("distinct"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 4, 12])).contains("below 12"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 3, 8])).contains("equally spaced"));
        assert!(msg(SinusCgc::slmaster().with_phase_subset(&[0, 2, 4, 6, 8])).contains("equally spaced"));
        assert_eq!(SinusCgc::slmaster().with_phase_subset(&[1, 5, 9]).unwrap().phase_subset(), &[1, 5, 9]);
        assert_eq!(SinusCgc::sinus_cgc(1920, 1080, 60, 12, 5).unwrap(), SinusCgc::slmaster());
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
        let codec = SinusCgc::sinus_cgc(240, 2, 12, 4, 5).unwrap();
        let kinds = codec.frames();
        let FrameStack::U8(f) = seen(&codec) else { unreachable!() };
        let f16 = FrameStack::U16(f.iter().map(|i| i.map(|&v| u16::from(v) * 256)).collect());
        let mut c16 = codec.clone();
        c16.thresholds.min_modulation *= 256.0;
        let a = codec.decode_maps(&FrameStack::U8(f), &kinds).unwrap();
        let b = c16.decode_maps(&f16, &kinds).unwrap();
        assert_eq!(a.status, b.status);
        assert_eq!(a.order, b.order);
        for (p, q) in a.coord.as_slice().iter().zip(b.coord.as_slice()) {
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
